//! `phevlab run` end to end on a one-day campaign, and `phevlab route import-sumo` on a small
//! SUMO run made here (skipped, saying so, where SUMO is absent).

use std::process::Command;

use crate::support::{phevlab, repo_root, success, temp_dir};

const ONE_DAY: &str = "name: one day\n\
grid:\n  ds_m: 25\n  soc: {min_percent: 20, max_percent: 90, step_percent: 2.5}\n  speed: {min_mps: 0, max_mps: 30, step_mps: 3}\n  accel: {min_mps2: -3, max_mps2: 2.4, step_mps2: 0.6}\n  engine_power: {max_kw: 133, points: 8}\n\
soc_full_percent: 45\n\
week: {routes: representative, days: 1}\n\
charging:\n  seed: 5\n  realistic: {frequencies: [1, 2], variations_per_frequency: 2}\n\
outputs: {figures: true, sample: false}\n";

#[test]
fn run_writes_the_tables_and_figures_of_a_one_day_campaign() {
    let tmp = temp_dir("run-one-day");
    let dir = tmp.path();
    let spec = dir.join("one-day.yaml");
    std::fs::write(&spec, ONE_DAY).unwrap();
    let out = dir.join("out");
    let o = phevlab(&[
        "run",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // Not a terminal: plain progress lines with an ETA.
    assert!(stderr.contains("% done, ETA"), "{stderr}");
    assert!(stderr.contains("backward stages solved (plain"), "{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["variations"], 4);
    assert_eq!(summary["routes"], 4);
    let cells = summary["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 4, "2 frequencies × 2 modes");
    for c in cells {
        let e = &c["energy_mj"];
        assert!(e["min"].as_f64().unwrap() <= e["median"].as_f64().unwrap());
        assert!(e["median"].as_f64().unwrap() <= e["max"].as_f64().unwrap());
    }
    let rows = std::fs::read_to_string(out.join("variations.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 4 * 2);
    assert!(rows.starts_with("frequency,variation,mode,charge_points,energy_mj"));
    assert!(out.join("regions.csv").is_file());
    for f in ["fig5_1_energy", "fig5_6_mpge", "fig5_12_utility_factor"] {
        assert!(out.join(format!("figures/{f}.svg")).is_file(), "{f}");
        assert!(out.join(format!("figures/{f}.png")).is_file(), "{f}");
    }
}

#[test]
fn a_split_plan_through_the_service_writes_the_same_tables_as_the_whole_plan_in_process() {
    let tmp = temp_dir("run-split");
    let dir = tmp.path();
    let whole = dir.join("whole.yaml");
    let split = dir.join("split.yaml");
    std::fs::write(&whole, ONE_DAY).unwrap();
    std::fs::write(&split, format!("{ONE_DAY}max_job_percent: 15\n")).unwrap();
    let jobs = |spec: &std::path::Path| {
        let o = success(&["run", spec.to_str().unwrap(), "--dry-run"]);
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| l.contains(" regions "))
            .count()
    };
    assert!(jobs(&split) > jobs(&whole), "the split must cut some job");
    let (a, b) = (dir.join("a"), dir.join("b"));
    success(&[
        "run",
        whole.to_str().unwrap(),
        "--in-process",
        "--out",
        a.to_str().unwrap(),
    ]);
    success(&[
        "run",
        split.to_str().unwrap(),
        "--workers",
        "2",
        "--out",
        b.to_str().unwrap(),
    ]);
    for file in ["variations.csv", "regions.csv"] {
        assert_eq!(
            std::fs::read_to_string(a.join(file)).unwrap(),
            std::fs::read_to_string(b.join(file)).unwrap(),
            "{file}"
        );
    }
}

#[test]
fn the_dry_run_prints_the_plan_its_calibrated_makespans_and_what_each_split_costs() {
    let quick = repo_root().join("campaigns/quick.yaml");
    let o = success(&["run", quick.to_str().unwrap(), "--dry-run"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("largest job: "), "{stderr}");
    assert!(stderr.contains("ms a backward stage"), "{stderr}");
    assert!(stderr.contains("ms a forward stage"), "{stderr}");
    // The split table: none first, then the percentages, each with more work and a smaller
    // (or equal) largest share than the plan without a split.
    let rows: Vec<Vec<String>> = stderr
        .lines()
        .skip_while(|l| !l.starts_with("max_job_percent"))
        .skip(2)
        .take_while(|l| l.starts_with("  "))
        .map(|l| l.split_whitespace().map(str::to_owned).collect())
        .collect();
    assert!(rows.len() >= 4, "{stderr}");
    assert_eq!(rows[0][0], "none");
    let pct = |s: &str| s.trim_end_matches('%').parse::<f64>().unwrap();
    let work = |r: &[String]| r[2].parse::<u64>().unwrap();
    assert_eq!(pct(&rows[0][3]), 0.0, "no split, no extra work");
    for r in &rows[1..] {
        assert!(work(r) >= work(&rows[0]), "{r:?}");
        assert!(pct(&r[4]) <= pct(&rows[0][4]) + 1e-9, "{r:?}");
        let spans: Vec<f64> = r[5].split('/').map(|x| x.parse().unwrap()).collect();
        assert_eq!(spans.len(), 5);
        assert!(
            spans.windows(2).all(|w| w[0] >= w[1]),
            "{r:?}: more workers, never slower"
        );
    }
    // The jobs listed on stdout are the plan's: one line per job.
    let stdout = String::from_utf8_lossy(&o.stdout);
    let jobs: usize = rows[0][1].parse().unwrap();
    assert_eq!(
        stdout.lines().filter(|l| l.contains(" regions ")).count(),
        jobs
    );
}

#[test]
fn run_refuses_a_bad_campaign_with_the_field_and_range() {
    let tmp = temp_dir("run-bad");
    let dir = tmp.path();
    let spec = dir.join("bad.yaml");
    std::fs::write(&spec, ONE_DAY.replace("days: 1", "days: 9")).unwrap();
    let o = phevlab(&[
        "run",
        spec.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("week.days") && stderr.contains("[1, 7]"),
        "{stderr}"
    );
}

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn import_sumo_turns_a_sumo_run_into_a_route_with_lane_limits_and_stops() {
    if !(have("sumo") && have("netconvert")) {
        eprintln!("SKIP: sumo/netconvert not installed (Debian package `sumo`), so the SUMO import test did not run");
        return;
    }
    let tmp = temp_dir("import-sumo");
    let dir = tmp.path();
    // 0 → 600 m at 50 km/h, an all-way stop, 600 → 1000 m at 30 km/h, cross streets at the stop.
    std::fs::write(
        dir.join("n.nod.xml"),
        r#"<nodes>
<node id="a" x="0" y="0" type="priority"/><node id="b" x="600" y="0" type="allway_stop"/>
<node id="c" x="1000" y="0" type="priority"/><node id="s" x="600" y="-150" type="priority"/>
<node id="t" x="600" y="150" type="priority"/></nodes>"#,
    )
    .unwrap();
    std::fs::write(dir.join("n.edg.xml"), r#"<edges>
<edge id="ab" from="a" to="b" numLanes="1" speed="13.89"/><edge id="bc" from="b" to="c" numLanes="1" speed="8.33"/>
<edge id="sb" from="s" to="b" numLanes="1" speed="8.33"/><edge id="bt" from="b" to="t" numLanes="1" speed="8.33"/></edges>"#).unwrap();
    std::fs::write(dir.join("r.rou.xml"), r#"<routes>
<vType id="van" accel="1.5" decel="2.5" sigma="0" speedFactor="1" speedDev="0" maxSpeed="40"/>
<vehicle id="v" type="van" depart="0" departSpeed="0" departPos="0" arrivalPos="max"><route edges="ab bc"/></vehicle></routes>"#).unwrap();
    let run = |cmd: &str, args: &[&str]| {
        let o = Command::new(cmd)
            .args(args)
            .current_dir(dir)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    run(
        "netconvert",
        &[
            "--node-files",
            "n.nod.xml",
            "--edge-files",
            "n.edg.xml",
            "-o",
            "n.net.xml",
            "--no-turnarounds",
            "true",
        ],
    );
    run(
        "sumo",
        &[
            "-n",
            "n.net.xml",
            "-r",
            "r.rou.xml",
            "--fcd-output",
            "fcd.xml",
            "--step-length",
            "1",
            "--no-step-log",
            "true",
        ],
    );
    let route = dir.join("route.yaml");
    success(&[
        "route",
        "import-sumo",
        "--net",
        dir.join("n.net.xml").to_str().unwrap(),
        "--fcd",
        dir.join("fcd.xml").to_str().unwrap(),
        "--name",
        "test corridor",
        "--out",
        route.to_str().unwrap(),
    ]);
    let r = shared::route::Route::from_file(&route).unwrap();
    // Distance driven: the two edges (netconvert shortens them at the junction, the internal
    // lane adds its length back).
    assert!((r.length_m - 1000.0).abs() < 15.0, "length {}", r.length_m);
    let limits: Vec<f64> = r.speed_limits.iter().map(|s| s.limit_mps).collect();
    assert_eq!(limits, vec![13.89, 8.33], "{:?}", r.speed_limits);
    assert!(
        (r.speed_limits[1].start_m - 600.0).abs() < 15.0,
        "{:?}",
        r.speed_limits
    );
    // The all-way stop is a stop sign just before the junction.
    assert_eq!(r.interior_stops().len(), 1, "{:?}", r.stops);
    assert!(
        (r.stops[0].position_m - 595.0).abs() < 15.0,
        "{:?}",
        r.stops
    );
    // It solves.
    success(&[
        "solve",
        "--route",
        route.to_str().unwrap(),
        "--gamma",
        "0.3",
        "--soc0",
        "0.5",
        "--json",
    ]);
    let _ = repo_root();
}
