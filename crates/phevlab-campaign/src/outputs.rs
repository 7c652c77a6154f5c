//! Assembling job results into the campaign's outputs, and writing them: `summary.json`,
//! `variations.csv`, `regions.csv`, `sample.csv`, and the figures (SVG and PNG) under `figures/`.
//!
//! Guarantees: `assemble` uses only results whose region key the plan asked for, and fails
//! naming the first region it lacks; the outputs are a pure function of the results.

use std::collections::HashMap;
use std::path::Path;

use super::figures::{self, Figure};
use super::metrics::{mean_std, mpg, mpge, mpge_gain_percent, quantiles};
use super::{
    Campaign, CampaignError, ChargeVariation, JobResult, JobSpec, Mode, PendingCell, RegionResult,
    RegionRow, SampleRow, Summary, SummaryCell, SummarySoFar, VariationKind, VariationRow,
    WorkSummary,
};
use crate::protocol::campaign::Stats;

/// One variation driven in one mode: its regions in order.
#[derive(Debug, Clone)]
pub struct Week<'a> {
    pub variation: &'a ChargeVariation,
    pub mode: Mode,
    pub regions: Vec<&'a RegionResult>,
}

/// Week totals and metrics of one variation and mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeekMetrics {
    pub energy_mj: f64,
    pub fuel_g: f64,
    pub battery_kwh: f64,
    pub travel_time_s: f64,
    pub distance_km: f64,
    pub cost: f64,
    pub mpg: Option<f64>,
    pub mpge: Option<f64>,
    pub utility_factor: f64,
    pub mean_region_km: f64,
    pub std_region_km: f64,
}

impl Week<'_> {
    pub fn metrics(&self) -> WeekMetrics {
        let sum = |f: fn(&RegionResult) -> f64| self.regions.iter().map(|r| f(r)).sum::<f64>();
        let distance_m = sum(|r| r.distance_m);
        let fuel_g = sum(|r| r.fuel_g);
        let battery_kwh = sum(|r| r.battery_kwh);
        let km: Vec<f64> = self.regions.iter().map(|r| r.distance_m / 1e3).collect();
        let (mean_region_km, std_region_km) = mean_std(&km);
        WeekMetrics {
            energy_mj: sum(|r| r.energy_j) / 1e6,
            fuel_g,
            battery_kwh,
            travel_time_s: sum(|r| r.travel_time_s),
            distance_km: distance_m / 1e3,
            cost: sum(|r| r.cost),
            mpg: mpg(distance_m, fuel_g),
            mpge: mpge(distance_m, fuel_g, battery_kwh),
            utility_factor: utility_factor(self.mode, sum(|r| r.cd_distance_m), distance_m),
            mean_region_km,
            std_region_km,
        }
    }
}

/// The utility factor (charge-depleting distance over distance) route by route; blank (NaN:
/// `NaN` in the CSV files, null in JSON, no summary statistics) grouped. A grouped plan blends
/// and reaches SoC_T only near a region's end, so its charge-depleting distance is most of the
/// region by construction and says nothing about the electric share; the thesis defines the UF
/// route by route only (see `campaigns/README.md`). Compare modes by MPGe.
fn utility_factor(mode: Mode, cd_distance_m: f64, distance_m: f64) -> f64 {
    match mode {
        Mode::RouteByRoute => cd_distance_m / distance_m,
        Mode::Grouped => f64::NAN,
    }
}

/// Everything a campaign writes.
#[derive(Debug, Clone)]
pub struct Outputs {
    pub summary: Summary,
    pub variations: Vec<VariationRow>,
    pub regions: Vec<RegionRow>,
    pub sample: Vec<SampleRow>,
    pub figures: Vec<Figure>,
}

/// What the summary's statistics are computed from: per week (by slot: variation × mode),
/// route by route's energy less grouped's and the MPGe gain (NaN where unknown), and the cells.
struct Tally {
    cells: Vec<SummaryCell>,
    pending: Vec<PendingCell>,
    savings: Vec<f64>,
    gain: Vec<f64>,
}

fn csv_text<T: serde::Serialize>(rows: &[T]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).expect("rows of plain fields serialise");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("CSV of UTF-8 fields")
}

fn region_label(i: usize, n: usize) -> String {
    match (i, i + 1 == n) {
        (0, true) => "Whole Week".into(),
        (0, false) => "From Start of Week to Charge 1".into(),
        (i, true) => format!("From Charge {i} to End of Week"),
        (i, false) => format!("From Charge {i} to Charge {}", i + 1),
    }
}

impl Campaign {
    /// The outputs from every job's result (in any order).
    pub fn assemble(&self, results: &[(JobSpec, JobResult)]) -> Result<Outputs, CampaignError> {
        let regions: Vec<&RegionResult> =
            results.iter().flat_map(|(_, r)| r.regions.iter()).collect();
        let (plain_backward, plain_forward) = self.plain_stages();
        let work = WorkSummary {
            jobs: results.len(),
            backward_stages_solved: results.iter().map(|(_, r)| r.stats.backward_stages).sum(),
            forward_stages_solved: results.iter().map(|(_, r)| r.stats.forward_stages).sum(),
            backward_stages_plain: plain_backward,
            forward_stages_plain: plain_forward,
        };
        self.assemble_regions(&regions, work)
    }

    /// The outputs from region results (from jobs or a cache), with the work they took.
    pub fn assemble_regions(
        &self,
        results: &[&RegionResult],
        work: WorkSummary,
    ) -> Result<Outputs, CampaignError> {
        let mut by_key: HashMap<&str, &RegionResult> = HashMap::new();
        for r in results {
            by_key.insert(&r.key, r);
        }
        let need = self.regions_needed();
        let region = |mode: Mode, (s, e): (usize, usize)| -> Result<&RegionResult, CampaignError> {
            let trace = need.get(&(s, e)).copied().unwrap_or(false);
            let key = self.region_key(mode, s, e, trace);
            by_key.get(key.as_str()).copied().ok_or_else(|| {
                CampaignError::Results(format!(
                    "no result for the {} region of routes {}..{} (key {key})",
                    mode.as_str(),
                    s + 1,
                    e
                ))
            })
        };
        let mut weeks: Vec<Week> = Vec::new();
        for v in self.all_variations() {
            for &mode in self.modes() {
                let regions = v
                    .regions()
                    .into_iter()
                    .map(|r| region(mode, r))
                    .collect::<Result<Vec<_>, _>>()?;
                weeks.push(Week {
                    variation: v,
                    mode,
                    regions,
                });
            }
        }
        let metrics: Vec<WeekMetrics> = weeks.iter().map(Week::metrics).collect();
        let study: Vec<usize> = (0..weeks.len())
            .filter(|&i| weeks[i].variation.kind != VariationKind::Sample)
            .collect();
        let slots: Vec<(&ChargeVariation, Mode)> =
            weeks.iter().map(|w| (w.variation, w.mode)).collect();
        let known: Vec<Option<&WeekMetrics>> = metrics.iter().map(Some).collect();
        let Tally {
            cells,
            savings,
            gain,
            ..
        } = self.tally(&slots, &known);
        let names = |r: usize| self.week.routes[r].label.clone();
        let mut variations = Vec::new();
        let mut regions = Vec::new();
        for &i in &study {
            let (w, m) = (&weeks[i], &metrics[i]);
            let v = w.variation;
            variations.push(VariationRow {
                frequency: v.frequency,
                variation: v.index,
                mode: w.mode,
                charge_points: v
                    .charges
                    .iter()
                    .map(|c| (c + 1).to_string())
                    .collect::<Vec<_>>()
                    .join(";"),
                energy_mj: m.energy_mj,
                fuel_g: m.fuel_g,
                battery_kwh: m.battery_kwh,
                travel_time_s: m.travel_time_s,
                distance_km: m.distance_km,
                mpg: m.mpg.unwrap_or(f64::NAN),
                mpge: m.mpge.unwrap_or(f64::NAN),
                utility_factor: m.utility_factor,
                cost: m.cost,
                mean_distance_between_charges_km: m.mean_region_km,
                std_distance_between_charges_km: m.std_region_km,
            });
            let n = w.regions.len();
            // Positions come from the variation: a result is shared by every region of equal
            // content (the same trip driven on two days has one key), so its own start and end
            // may be another day's.
            for (k, (r, (start, end))) in w.regions.iter().zip(v.regions()).enumerate() {
                regions.push(RegionRow {
                    frequency: v.frequency,
                    variation: v.index,
                    mode: w.mode,
                    region: k,
                    label: region_label(k, n),
                    first_route: names(start),
                    last_route: names(end - 1),
                    energy_mj: r.energy_j / 1e6,
                    fuel_g: r.fuel_g,
                    battery_kwh: r.battery_kwh,
                    travel_time_s: r.travel_time_s,
                    distance_km: r.distance_m / 1e3,
                    soc_end_percent: r.soc_end * 100.0,
                    mpge: mpge(r.distance_m, r.fuel_g, r.battery_kwh).unwrap_or(f64::NAN),
                    utility_factor: utility_factor(r.mode, r.cd_distance_m, r.distance_m),
                    cost: r.cost,
                });
            }
        }
        let sample = self.sample_rows(&weeks);
        let summary = Summary {
            campaign: self.file.name.clone(),
            variations: self.variations.len(),
            routes: self.week.routes.len(),
            week_distance_km: self.course.length_m() / 1e3,
            cells,
            work,
        };
        let figures = if self.file.outputs.figures {
            figures::all(self, &weeks, &metrics, &savings, &gain)
        } else {
            Vec::new()
        };
        Ok(Outputs {
            summary,
            variations,
            regions,
            sample,
            figures,
        })
    }

    /// The summary's cells known so far, from the results of the jobs finished until now (in
    /// any order): a (frequency, mode) cell is given once every week it summarises is solved,
    /// with each one's week in the other mode (savings and gain compare the two); it is then the
    /// cell `assemble` will give. The other cells are pending, with how many weeks they have.
    pub fn summary_so_far(&self, results: &[(JobSpec, JobResult)]) -> SummarySoFar {
        let by_key: HashMap<&str, &RegionResult> = results
            .iter()
            .flat_map(|(_, r)| r.regions.iter())
            .map(|r| (r.key.as_str(), r))
            .collect();
        let need = self.regions_needed();
        let mut slots: Vec<(&ChargeVariation, Mode)> = Vec::new();
        let mut weeks: Vec<Option<Week>> = Vec::new();
        for v in self.all_variations() {
            for &mode in self.modes() {
                let regions = v
                    .regions()
                    .into_iter()
                    .map(|(s, e)| {
                        let trace = need.get(&(s, e)).copied().unwrap_or(false);
                        by_key
                            .get(self.region_key(mode, s, e, trace).as_str())
                            .copied()
                    })
                    .collect::<Option<Vec<_>>>();
                slots.push((v, mode));
                weeks.push(regions.map(|regions| Week {
                    variation: v,
                    mode,
                    regions,
                }));
            }
        }
        let metrics: Vec<Option<WeekMetrics>> = weeks
            .iter()
            .map(|w| w.as_ref().map(Week::metrics))
            .collect();
        let known: Vec<Option<&WeekMetrics>> = metrics.iter().map(Option::as_ref).collect();
        let tally = self.tally(&slots, &known);
        SummarySoFar {
            complete: tally.pending.is_empty() && weeks.iter().all(Option::is_some),
            cells: tally.cells,
            pending: tally.pending,
        }
    }

    /// Savings, gain and the summary's cells from the weeks' metrics (`None`: a week not solved
    /// yet). A cell is computed only when all of its weeks and their other-mode weeks are known.
    fn tally(&self, slots: &[(&ChargeVariation, Mode)], metrics: &[Option<&WeekMetrics>]) -> Tally {
        let study: Vec<usize> = (0..slots.len())
            .filter(|&i| slots[i].0.kind != VariationKind::Sample)
            .collect();
        let other_mode = |i: usize| -> Option<usize> {
            let (variation, mode) = slots[i];
            study
                .iter()
                .copied()
                .find(|&j| j != i && std::ptr::eq(slots[j].0, variation) && slots[j].1 != mode)
        };
        // Savings and gain per week, route by route against grouped (same value in both cells).
        let mut savings = vec![f64::NAN; slots.len()];
        let mut gain = vec![f64::NAN; slots.len()];
        for &i in &study {
            if let Some(j) = other_mode(i) {
                let (r, g) = if slots[i].1 == Mode::RouteByRoute {
                    (i, j)
                } else {
                    (j, i)
                };
                if let (Some(mr), Some(mg)) = (metrics[r], metrics[g]) {
                    savings[i] = mr.energy_mj - mg.energy_mj;
                    if let (Some(g_mpge), Some(r_mpge)) = (mg.mpge, mr.mpge) {
                        gain[i] = mpge_gain_percent(g_mpge, r_mpge);
                    }
                }
            }
        }
        let mut frequencies: Vec<usize> = study.iter().map(|&i| slots[i].0.frequency).collect();
        frequencies.sort_unstable();
        frequencies.dedup();
        let stats = |values: Vec<f64>| {
            quantiles(&values).unwrap_or(Stats {
                count: 0,
                min: f64::NAN,
                q1: f64::NAN,
                median: f64::NAN,
                q3: f64::NAN,
                max: f64::NAN,
                mean: f64::NAN,
            })
        };
        let mut cells = Vec::new();
        let mut pending = Vec::new();
        for &f in &frequencies {
            for &mode in self.modes() {
                let idx: Vec<usize> = study
                    .iter()
                    .copied()
                    .filter(|&i| slots[i].0.frequency == f && slots[i].1 == mode)
                    .collect();
                let known = |i: usize| {
                    metrics[i].is_some() && other_mode(i).is_none_or(|j| metrics[j].is_some())
                };
                let weeks_known = idx.iter().filter(|&&i| known(i)).count();
                if weeks_known < idx.len() {
                    pending.push(PendingCell {
                        frequency: f,
                        mode,
                        weeks_known,
                        weeks: idx.len(),
                    });
                    continue;
                }
                let week = |i: usize| metrics[i];
                let pick = |g: &dyn Fn(&WeekMetrics) -> f64| {
                    stats(idx.iter().filter_map(|&i| week(i)).map(g).collect())
                };
                let pick_at = |per_week: &[f64]| stats(idx.iter().map(|&i| per_week[i]).collect());
                cells.push(SummaryCell {
                    frequency: f,
                    mode,
                    energy_mj: pick(&|m| m.energy_mj),
                    energy_savings_mj: pick_at(&savings),
                    fuel_g: pick(&|m| m.fuel_g),
                    battery_kwh: pick(&|m| m.battery_kwh),
                    mpg: pick(&|m| m.mpg.unwrap_or(f64::INFINITY)),
                    mpge: pick(&|m| m.mpge.unwrap_or(f64::INFINITY)),
                    mpge_gain_percent: pick_at(&gain),
                    utility_factor: pick(&|m| m.utility_factor),
                });
            }
        }
        Tally {
            cells,
            pending,
            savings,
            gain,
        }
    }

    fn sample_rows(&self, weeks: &[Week]) -> Vec<SampleRow> {
        let find = |mode: Mode| {
            weeks
                .iter()
                .find(|w| w.variation.kind == VariationKind::Sample && w.mode == mode)
        };
        let (Some(rbr), Some(grp)) = (find(Mode::RouteByRoute), find(Mode::Grouped)) else {
            return Vec::new();
        };
        // Each leg with its route's position in the variation (not the shared result's own).
        let legs = |w: &Week| -> Vec<(usize, crate::protocol::campaign::LegResult)> {
            w.regions
                .iter()
                .zip(w.variation.regions())
                .flat_map(|(r, (start, _))| {
                    r.legs
                        .iter()
                        .enumerate()
                        .map(move |(i, leg)| (start + i, leg.clone()))
                })
                .collect()
        };
        let (a, b) = (legs(rbr), legs(grp));
        let mut rows: Vec<SampleRow> = a
            .iter()
            .zip(&b)
            .map(|((route, x), (_, y))| SampleRow {
                route: self.week.routes[*route].label.clone(),
                distance_m: x.distance_m,
                fuel_g_route_by_route: x.fuel_g,
                fuel_g_grouped: y.fuel_g,
                battery_kwh_route_by_route: x.battery_kwh,
                battery_kwh_grouped: y.battery_kwh,
                travel_time_s_route_by_route: x.travel_time_s,
                travel_time_s_grouped: y.travel_time_s,
                soc_end_route_by_route: x.soc_end,
                soc_end_grouped: y.soc_end,
            })
            .collect();
        let total = |f: fn(&SampleRow) -> f64| rows.iter().map(f).sum::<f64>();
        let last = rows.last().cloned();
        if let Some(last) = last {
            let t = SampleRow {
                route: "Sample Total".into(),
                distance_m: total(|r| r.distance_m),
                fuel_g_route_by_route: total(|r| r.fuel_g_route_by_route),
                fuel_g_grouped: total(|r| r.fuel_g_grouped),
                battery_kwh_route_by_route: total(|r| r.battery_kwh_route_by_route),
                battery_kwh_grouped: total(|r| r.battery_kwh_grouped),
                travel_time_s_route_by_route: total(|r| r.travel_time_s_route_by_route),
                travel_time_s_grouped: total(|r| r.travel_time_s_grouped),
                soc_end_route_by_route: last.soc_end_route_by_route,
                soc_end_grouped: last.soc_end_grouped,
            };
            rows.push(t);
        }
        rows
    }
}

impl Outputs {
    /// Writes every output into `dir` (created if missing); figures go to `dir/figures/`.
    /// Every output file, as (relative path with `/`, bytes), in memory: what `write` writes and
    /// what the coordinator serves, byte for byte.
    pub fn files(&self) -> Result<Vec<(String, Vec<u8>)>, CampaignError> {
        let json = serde_json::to_string_pretty(&self.summary).expect("summary serialises");
        let mut out = vec![
            ("summary.json".to_owned(), json.into_bytes()),
            (
                "variations.csv".to_owned(),
                csv_text(&self.variations).into_bytes(),
            ),
            (
                "regions.csv".to_owned(),
                csv_text(&self.regions).into_bytes(),
            ),
            ("sample.csv".to_owned(), csv_text(&self.sample).into_bytes()),
        ];
        for f in &self.figures {
            let png = crate::svg::png(&f.svg).map_err(|e| CampaignError::Write {
                path: format!("figures/{}.png", f.name),
                source: std::io::Error::other(e),
            })?;
            out.push((
                format!("figures/{}.svg", f.name),
                f.svg.clone().into_bytes(),
            ));
            out.push((format!("figures/{}.png", f.name), png));
        }
        Ok(out)
    }

    pub fn write(&self, dir: &Path) -> Result<(), CampaignError> {
        for (name, bytes) in self.files()? {
            let path = dir.join(&name);
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent).map_err(|source| CampaignError::Write {
                    path: parent.display().to_string(),
                    source,
                })?;
            }
            std::fs::write(&path, bytes).map_err(|source| CampaignError::Write {
                path: path.display().to_string(),
                source,
            })?;
        }
        Ok(())
    }
}
