//! The exported problem reproduces the solver: a small backward recursion written only from the
//! files of `phevlab solve --export-problem` and the rules in `problem.json` (no `shared::dp`
//! code) finds the solver's backward value to 1e-9 relative.

use std::collections::HashMap;
use std::path::Path;

use crate::support::{phevlab, success, temp_dir};

const INF: f64 = f64::INFINITY;

fn num(s: &str) -> f64 {
    s.trim()
        .parse()
        .unwrap_or_else(|_| panic!("not a number: `{s}`"))
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

/// One feasible arc of a transitions table.
struct Arc {
    v_next: f64,
    dt: f64,
    p_batt: f64,
    p_floor: f64,
    cost: f64,
}

/// The evaluator's view of the exported problem.
struct Exported {
    soc: Vec<f64>,
    voc: Vec<f64>,
    r0: Vec<f64>,
    i_max: Vec<f64>,
    i_min: Vec<f64>,
    speeds: Vec<f64>,
    soc_min_grid: f64,
    soc_step: f64,
    soc_floor: f64,
    soc_top: f64,
    soc_terminal: f64,
    capacity_c: f64,
    cost_per_w: f64,
    /// Per stage: (limit, condition id).
    stages: Vec<(f64, usize)>,
    /// Per condition, per speed node: the feasible arcs.
    arcs: HashMap<usize, Vec<Vec<Arc>>>,
    /// Per stage, per speed node: (boundary SoC, knot value).
    knots: HashMap<usize, Vec<(f64, f64)>>,
}

impl Exported {
    fn read(dir: &Path) -> Exported {
        let p: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("problem.json")).unwrap())
                .unwrap();
        let f = |k: &str| p[k].as_f64().unwrap_or_else(|| panic!("{k}"));
        let speeds: Vec<f64> = p["speed_nodes_mps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let nodes = csv_rows(&dir.join("soc_nodes.csv"));
        let col = |i: usize| nodes.iter().map(|r| num(&r[i])).collect::<Vec<f64>>();
        let stages: Vec<(f64, usize)> = csv_rows(&dir.join("stages.csv"))
            .iter()
            .map(|r| (num(&r[2]), r[5].trim().parse().unwrap()))
            .collect();
        let mut arcs = HashMap::new();
        for &(_, c) in &stages {
            arcs.entry(c).or_insert_with(|| {
                let mut per_speed: Vec<Vec<Arc>> = speeds.iter().map(|_| Vec::new()).collect();
                for r in csv_rows(&dir.join(format!("transitions_{c}.csv"))) {
                    if r[4] != "1" {
                        continue;
                    }
                    let j = speeds.iter().position(|&v| v == num(&r[0])).unwrap();
                    per_speed[j].push(Arc {
                        v_next: num(&r[6]),
                        dt: num(&r[7]),
                        p_batt: num(&r[9]),
                        cost: num(&r[10]),
                        p_floor: num(&r[11]),
                    });
                }
                per_speed
            });
        }
        let mut knots: HashMap<usize, Vec<(f64, f64)>> = HashMap::new();
        for r in csv_rows(&dir.join("knots.csv")) {
            let k: usize = r[0].parse().unwrap();
            knots.entry(k).or_default().push((num(&r[2]), num(&r[3])));
        }
        Exported {
            soc: col(0),
            voc: col(1),
            r0: col(2),
            i_max: col(3),
            i_min: col(4),
            speeds,
            soc_min_grid: f("soc_min_grid"),
            soc_step: f("soc_step"),
            soc_floor: f("soc_floor"),
            soc_top: f("soc_top"),
            soc_terminal: f("soc_terminal"),
            capacity_c: f("capacity_c"),
            cost_per_w: f("gamma") / (f("fuel_norm_gps") * f("fuel_lhv_jpg")),
            stages,
            arcs,
            knots,
        }
    }

    fn x_of(&self, soc: f64) -> f64 {
        (soc - self.soc_min_grid) / self.soc_step
    }

    /// The 1-D rule of `rules` at fractional index x.
    fn along(&self, nodes: &[f64], x: f64, knot: (f64, f64)) -> f64 {
        let (xb, vb) = knot;
        if x < xb - 1e-10 {
            return INF;
        }
        let knot_rule = || if (x - xb).abs() <= 1e-9 { vb } else { INF };
        let i0 = x.floor() as usize;
        let t = x - i0 as f64;
        let a = nodes[i0];
        if i0 + 1 >= nodes.len() {
            return if a < INF { a } else { knot_rule() };
        }
        let b = nodes[i0 + 1];
        match (a < INF, b < INF) {
            (true, true) => a + t * (b - a),
            (true, false) => {
                if t < 1e-9 {
                    a
                } else {
                    INF
                }
            }
            (false, true) => {
                if t > 1.0 - 1e-9 {
                    return b;
                }
                let span = (i0 + 1) as f64 - xb;
                if span <= 1e-9 {
                    b
                } else {
                    vb + (x - xb).max(0.0) / span * (b - vb)
                }
            }
            (false, false) => knot_rule(),
        }
    }

    /// J_{k+1} (node values `j`, knots of stage k + 1) at (SoC, v).
    fn value(&self, j: &[Vec<f64>], knots: &[(f64, f64)], soc: f64, v: f64) -> f64 {
        let n = self.soc.len();
        let x = self.x_of(soc);
        if !(x >= -1e-9 && x <= (n - 1) as f64 + 1e-9) {
            return INF;
        }
        let x = x.clamp(0.0, (n - 1) as f64);
        let s = &self.speeds;
        if v < 0.0 || v > s[s.len() - 1] + 1e-9 {
            return INF;
        }
        let mut lo = s
            .iter()
            .rposition(|&sv| sv <= v)
            .unwrap_or(0)
            .min(s.len() - 2);
        let mut w = ((v - s[lo]) / (s[lo + 1] - s[lo])).clamp(0.0, 1.0);
        if w < 1e-9 {
            w = 0.0;
        } else if w > 1.0 - 1e-9 {
            lo += 1;
            w = 0.0;
        }
        let own = |r: usize| (self.x_of(knots[r].0), knots[r].1);
        if w == 0.0 {
            return self.along(&j[lo], x, own(lo));
        }
        let (klo, khi) = (own(lo), own(lo + 1));
        if klo.0 == INF || khi.0 == INF {
            return INF;
        }
        let xb = klo.0.max(khi.0);
        let top = (n - 1) as f64;
        let (flo, fhi) = (
            self.along(&j[lo], xb.min(top), klo),
            self.along(&j[lo + 1], xb.min(top), khi),
        );
        if flo == INF || fhi == INF {
            return INF;
        }
        let slice: Vec<f64> = j[lo]
            .iter()
            .zip(&j[lo + 1])
            .map(|(&a, &b)| {
                if a < INF && b < INF {
                    a + w * (b - a)
                } else {
                    INF
                }
            })
            .collect();
        self.along(&slice, x, (xb, flo + w * (fhi - flo)))
    }

    /// The battery rule over one arc from SoC node i: (SoC_next, p_eff), or None.
    fn battery(&self, i: usize, a: &Arc) -> Option<(f64, f64)> {
        let (voc, r0, c) = (self.voc[i], self.r0[i], self.capacity_c);
        let current = |p: f64| {
            let d = voc * voc - 4.0 * r0 * p;
            (d >= 0.0).then(|| (voc - d.sqrt()) / (2.0 * r0))
        };
        let cur = current(a.p_batt)?;
        if cur > self.i_max[i] {
            return None;
        }
        let s = self.soc[i];
        if cur >= self.i_min[i] && s - cur * a.dt / c <= self.soc_top {
            return Some((s - cur * a.dt / c, a.p_batt));
        }
        let i_low = self.i_min[i].max(-(self.soc_top - s) * c / a.dt).min(0.0);
        if a.p_floor <= a.p_batt || current(a.p_floor).is_none_or(|f| f < i_low) {
            return None;
        }
        Some((s - i_low * a.dt / c, voc * i_low - r0 * i_low * i_low))
    }

    /// The backward recursion of `rules`; returns J_0 at (SoC0, 0).
    fn backward_value(&self, soc0: f64) -> f64 {
        let (n_soc, n_v) = (self.soc.len(), self.speeds.len());
        let n = self.stages.len();
        let in_window =
            |i: usize| self.soc[i] >= self.soc_floor - 1e-12 && self.soc[i] <= self.soc_top + 1e-12;
        let mut j: Vec<Vec<f64>> = (0..n_v)
            .map(|r| {
                (0..n_soc)
                    .map(|i| {
                        let ok = r == 0
                            && self.soc[i] >= self.soc_terminal.max(self.soc_floor) - 1e-12
                            && self.soc[i] <= self.soc_top + 1e-12;
                        if ok {
                            0.0
                        } else {
                            INF
                        }
                    })
                    .collect()
            })
            .collect();
        for k in (0..n).rev() {
            let (limit, cond) = self.stages[k];
            let knots_next = &self.knots[&(k + 1)];
            let arcs = &self.arcs[&cond];
            let mut now = vec![vec![INF; n_soc]; n_v];
            for r in 0..n_v {
                if self.speeds[r] > limit + 1e-9 {
                    continue;
                }
                for i in (0..n_soc).filter(|&i| in_window(i)) {
                    let mut best = INF;
                    for a in &arcs[r] {
                        let Some((soc_next, p_eff)) = self.battery(i, a) else {
                            continue;
                        };
                        let rise = self.cost_per_w * (p_eff - a.p_batt) * a.dt;
                        best = best
                            .min(a.cost + rise + self.value(&j, knots_next, soc_next, a.v_next));
                    }
                    now[r][i] = best;
                }
            }
            j = now;
        }
        self.value(&j, &self.knots[&0], soc0, 0.0)
    }
}

#[test]
fn an_evaluator_written_from_the_export_alone_reproduces_the_backward_value() {
    // The short urban route crosses SoC_min (25.83 %, between nodes) from a CS start and the
    // top of the window from 90 %: the knots, the floor and the regeneration cut all act.
    // From 27 % the band refinement (the default --refine 10) keeps its plan and the export is
    // the band's finer grid; from 90 % the band is the whole window, so the thesis grid as given
    // (--refine 1) keeps the test short.
    for (gamma, soc0, refine) in [("0.4", "0.27", "10"), ("0.5", "0.9", "1")] {
        let tmp = temp_dir(&format!("export-eval-{gamma}-{soc0}"));
        let dir = tmp.path();
        let out = success(&[
            "solve",
            "--route",
            "campaigns/routes/short-urban.yaml",
            "--gamma",
            gamma,
            "--soc0",
            soc0,
            "--json",
            "--refine",
            refine,
            "--export-problem",
            dir.to_str().unwrap(),
        ]);
        let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let solver = d["backward_value"].as_f64().unwrap();
        if refine == "10" {
            // The refined plan is the reported one, and its grid is the one exported.
            let step = d["refined_soc_grid"]["step"].as_f64();
            assert!(step.is_some(), "the band refinement kept no plan: {d}");
        }
        let evaluator = Exported::read(dir).backward_value(num(soc0));
        eprintln!("γ {gamma}, SoC0 {soc0}: evaluator {evaluator}, solver {solver}");
        assert!(
            (evaluator - solver).abs() <= 1e-9 * solver.abs(),
            "γ {gamma}, SoC0 {soc0}: evaluator {evaluator} vs solver {solver}"
        );
    }
}

#[test]
fn simulate_replays_a_solved_plan_beside_the_plans_own_totals() {
    let dir = temp_dir("replay-plan");
    let plan = dir.path().join("plan.json");
    let route = "campaigns/routes/short-urban.yaml";
    success(&[
        "solve",
        "--route",
        route,
        "--gamma",
        "0.4",
        "--soc0",
        "0.5",
        "--out",
        plan.to_str().unwrap(),
    ]);
    let out = success(&[
        "simulate",
        "--plan",
        plan.to_str().unwrap(),
        "--route",
        route,
        "--soc0",
        "0.5",
        "--json",
    ]);
    let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (got, want) = (&d["replay"], &d["plan"]);
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    assert!(
        (f(got, "battery_kwh") - f(want, "battery_kwh")).abs() <= 0.01 * f(want, "battery_kwh"),
        "{d}"
    );
    assert!(
        (f(got, "soc_final") - f(want, "soc_final")).abs() <= 0.002,
        "{d}"
    );
    // `--out -`: the replayed series alone on standard output, the whole summary (its column
    // header included) on standard error.
    let out = success(&[
        "simulate",
        "--plan",
        plan.to_str().unwrap(),
        "--route",
        route,
        "--soc0",
        "0.5",
        "--out",
        "-",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let header = stdout.lines().next().unwrap_or("");
    assert!(header.starts_with("time_s,"), "{header}");
    let columns = header.split(',').count();
    assert!(
        stdout.lines().all(|l| l.split(',').count() == columns),
        "a line that is not a CSV row on standard output"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("replay") && stderr.contains("plan"),
        "{stderr}"
    );
    let out = phevlab(&[
        "simulate",
        "--plan",
        plan.to_str().unwrap(),
        "--route",
        route,
        "--soc0",
        "0.6",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("plan's initial SoC"),
        "{err}"
    );
}

#[test]
fn solve_reports_its_certified_gap_and_the_gap_to_a_finer_grid() {
    let out = success(&[
        "solve",
        "--route",
        "campaigns/routes/short-urban.yaml",
        "--gamma",
        "0.5",
        "--soc0",
        "0.3",
        "--check-gap",
        "4",
        "--json",
    ]);
    let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = |k: &str| d[k].as_f64().unwrap_or_else(|| panic!("{k} in {d}"));
    let (cost, back, gap) = (f("cost"), f("backward_value"), f("certified_gap"));
    assert!((gap - (cost - back).abs() / cost).abs() < 1e-12, "{d}");
    // The band refinement keeps a plan only when it is cheaper than the thesis-grid one.
    assert!(cost <= f("coarse_cost") + 1e-9, "{d}");
    assert!(f("min_soc") >= 0.2583 - 1e-11, "{d}");
    let excess = d["check_gap"]["plan_excess"].as_f64().unwrap();
    assert!(
        excess.abs() < 0.01,
        "the plan is {excess} from the 4× finer optimum: {d}"
    );
}
