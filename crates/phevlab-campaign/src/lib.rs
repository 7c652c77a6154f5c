//! Charging-behaviour campaigns (thesis ch. 4-5): a week of routes, charging variations drawn by
//! Algorithm 4.1 (and the extended uniform placement), each week optimised route by route and
//! grouped, solved so that no subproblem is solved twice, and summarised (Eqs. 2.37, 5.1-5.3,
//! utility factor) into tables and figures.
//!
//! # The contract (stable; the runner service builds on it)
//!
//! Wire types live in [`crate::protocol::campaign`]: [`CampaignFile`] (the YAML spec,
//! `deny_unknown_fields`), [`JobSpec`] (one unit of distinct work, with a content `key`),
//! [`JobResult`] (per-region results), and the output rows ([`Summary`] = `summary.json`,
//! [`VariationRow`], [`RegionRow`], [`SampleRow`]).
//!
//! ```text
//! let campaign = Campaign::from_yaml_str(text, "campaigns/quick.yaml")?; // or Campaign::from_file(path)
//! let jobs: Vec<JobSpec> = campaign.plan();              // distinct work only, largest first
//! let result: JobResult = campaign::execute(&campaign, &jobs[i])?;   // pure, deterministic
//! let outputs: Outputs = campaign.assemble(&[(job, result), ...])?;  // every job's result
//! outputs.write(Path::new("out"))?;  // summary.json, variations.csv, regions.csv, sample.csv, figures/
//! ```
//!
//! - [`Campaign::from_yaml_str`] validates everything once: unknown fields and malformed YAML
//!   are errors with line and column; out-of-range values name the field path and the allowed
//!   range. Relative paths (`vehicle`, `week.routes`) resolve against the campaign file's
//!   folder; a campaign naming only built-in inputs (`vehicle: builtin`, `week.routes:
//!   representative`, an inline or absent `grid`) is self-contained: its YAML text is all a
//!   stateless worker needs to rebuild it.
//! - [`Campaign::plan`] is deterministic: the same campaign gives the same jobs with the same keys
//!   in the same order (largest `backward_stages` first, so that several workers stay busy and
//!   the longest job starts first).
//! - [`execute`] is a pure function of the campaign's content and the job: equal keys, equal
//!   results, bit for bit, on any machine running the same build. It uses rayon inside (the
//!   solver's speed rows, the forward passes of a job). An infeasible route is a
//!   [`CampaignError::Infeasible`] naming the route(s) and the reason.
//! - [`Campaign::assemble`] needs one result for every region of the plan (matched by region key)
//!   and fails, naming the first missing region, otherwise. [`Campaign::assemble_regions`] does
//!   the same from region results gathered any way (jobs, a cache, a database).
//! - [`Campaign::plan_excluding`] plans only the regions whose keys are not already known (a
//!   cache): `phevlab run --cache DIR` keeps `<region key>.json` files, and two campaigns that
//!   share work share them. [`Campaign::regions_needed`] and [`Campaign::region_key`] list the
//!   keys a campaign needs. JSON round trips are exact (serde_json `float_roundtrip`).
//!
//! # Never the same subproblem twice
//!
//! Every region between two charges starts at the full SoC (the week's start counts as a
//! charge), so a grouped region's result depends only on its first and last route: all regions
//! that end at one charge share one backward pass, with a forward pass from each start. Route by
//! route, a route's cost-to-go does not depend on its start SoC and a chain cannot look ahead, so
//! one chain per start gives the regions ending anywhere after it. The week is cut into stages
//! once ([`Campaign::course`]) and every problem is a slice of it ([`Course::slice`]): a region
//! solved inside a longer backward pass is then the same problem as the region solved alone.
//! Keys hash the content a result depends on (vehicle, grids, ds, γ, SoC settings, the routes'
//! stages, the key schema), never names or positions, so two campaigns that share work share
//! keys.

mod budget;
mod charging;
mod check;
mod exec;
mod figures;
mod local;
mod metrics;
mod outputs;
mod plan;
mod resources;
mod week;
mod week_builtin;

use std::path::Path;

use crate::files::FileSource;

pub use crate::protocol::campaign::{
    CampaignFile, JobResult, JobSpec, LegResult, Mode, PendingCell, RegionResult, RegionRow,
    RegionSpec, SampleRow, Stats, Summary, SummaryCell, SummarySoFar, VariationRow, WorkSummary,
};
pub use budget::{
    PlanBudget, MAX_CHARGES_DRAWN, MAX_COURSE_STAGES, MAX_REGIONS, MAX_WEEK_POINTS, MAX_WEEK_TRIPS,
};
pub use charging::{ChargeVariation, VariationKind};
pub use exec::{execute, KEEP_ALL_TABLES_BYTES};
pub use local::DEFAULT_JOBS_AT_ONCE;
pub use metrics::quantiles;
pub use outputs::Outputs;
pub use resources::JobResources;
pub use week::{Week, WeekRoute};

use crate::dp::problem::GridSpec;
use crate::dp::{CostOptions, Course, Scenario};
use crate::limits::OutOfRange;
use crate::vehicle::Vehicle;

/// Everything that can be wrong with a campaign.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    /// Malformed YAML or an unknown field; the message carries line and column.
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    /// A value out of range: `field` is its path (`charging.realistic.frequencies[1]`).
    #[error("{file}: {field}: {message}")]
    Invalid {
        file: String,
        field: String,
        message: String,
    },
    /// A route (or region) has no feasible trajectory.
    #[error("infeasible: {what}: {reason}")]
    Infeasible { what: String, reason: String },
    #[error("solver: {0}")]
    Solve(String),
    /// Results handed to `assemble` do not cover the plan.
    #[error("results: {0}")]
    Results(String),
    #[error("{path}: cannot write: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
}

/// The finest band refinement a campaign may ask for (`refine`): 20 × the SoC grid's nodes.
pub const MAX_REFINE: usize = 20;

/// A validated campaign, resolved into SI and into the week's course.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub file: CampaignFile,
    /// Where the spec came from (for messages).
    pub source: String,
    /// The vehicle, the grid and γ, SoC_T, P_aux (the vehicle file's) of Eqs. (3.4)-(3.6):
    /// every problem of the campaign is `scenario.problem(a slice of course)`.
    pub scenario: Scenario,
    /// The SoC a charge restores and the week starts at.
    pub soc_full: f64,
    pub week: Week,
    /// The whole week cut into stages once; every problem is a slice of it.
    pub course: Course,
    /// Node of the course where route r starts (`joins[r]`) and ends (`joins[r + 1]`).
    pub joins: Vec<usize>,
    pub variations: Vec<ChargeVariation>,
    /// Table 4.3's sample (charges at work on Monday and at home on Tuesday, three days), when
    /// asked for and the week has three days.
    pub sample: Option<ChargeVariation>,
    settings_key: String,
    route_keys: Vec<String>,
}

impl Campaign {
    pub fn from_file(path: &Path) -> Result<Campaign, CampaignError> {
        let file = path.display().to_string();
        let text = crate::files::read_regular_file(path).map_err(|source| CampaignError::Io {
            file: file.clone(),
            source,
        })?;
        Campaign::from_yaml_str(&text, &file)
    }

    /// Reads the campaign file at `path` and every file it names, validated: what a client sends
    /// to the coordinator. The bundle's file names are logical paths relative to the campaign
    /// file's folder, so no path of this machine travels with it.
    pub fn bundle_file(
        path: &Path,
    ) -> Result<(Campaign, crate::protocol::queue::CampaignBundle), CampaignError> {
        use crate::protocol::queue::{CampaignBundle, SpecFormat};
        let file = path.display().to_string();
        let text = crate::files::read_regular_file(path).map_err(|source| CampaignError::Io {
            file: file.clone(),
            source,
        })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "campaign.yaml".to_owned());
        let disk = crate::files::Disk::rooted(dir);
        let recorder = crate::files::Recorder::new(&disk);
        let campaign = Campaign::from_yaml_in(&text, &name, &recorder)?;
        let format = if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        {
            SpecFormat::Json
        } else {
            SpecFormat::Yaml
        };
        let bundle = CampaignBundle {
            spec: text,
            format,
            source: name,
            files: recorder.into_bundle().files,
        };
        Ok((campaign, bundle))
    }

    /// Parses and validates a campaign; relative paths resolve against `file`'s folder on disk.
    pub fn from_yaml_str(text: &str, file: &str) -> Result<Campaign, CampaignError> {
        Campaign::from_yaml_in(text, file, &crate::files::Disk::here())
    }

    /// Parses and validates a campaign whose named files (vehicle, week, routes, maps) come from
    /// `files`, by logical path relative to `file`'s folder: the coordinator and the workers
    /// pass the [`crate::files::Bundle`] sent with the submission and never open a path.
    pub fn from_yaml_in(
        text: &str,
        file: &str,
        files: &dyn FileSource,
    ) -> Result<Campaign, CampaignError> {
        Campaign::from_yaml_budgeted(text, file, files, &PlanBudget::unlimited())
    }

    /// [`Campaign::from_yaml_in`] within a planning budget (the coordinator's `--max-plan-s`,
    /// cancelled when the submitter goes away).
    pub fn from_yaml_budgeted(
        text: &str,
        file: &str,
        files: &dyn FileSource,
        budget: &PlanBudget,
    ) -> Result<Campaign, CampaignError> {
        let parsed: CampaignFile =
            serde_saphyr::from_str(text).map_err(|e| CampaignError::Parse {
                file: file.to_owned(),
                message: e.to_string(),
            })?;
        let base = crate::files::parent(file);
        let week = Week::load_budgeted(&parsed.week, file, files, base, budget)?;
        Campaign::with_week_budgeted(parsed, week, file, files, base, budget)
    }

    pub fn from_parsed(
        f: CampaignFile,
        file: &str,
        base_dir: &Path,
    ) -> Result<Campaign, CampaignError> {
        let disk = crate::files::Disk::here();
        let base = base_dir.display().to_string();
        let week = Week::load(&f.week, file, &disk, &base)?;
        Campaign::with_week_in(f, week, file, &disk, &base)
    }

    /// A campaign on a week already read (`f.week` is then only a label); a vehicle file is
    /// read from the disk relative to `base_dir`.
    pub fn with_week(
        f: CampaignFile,
        week: Week,
        file: &str,
        base_dir: &Path,
    ) -> Result<Campaign, CampaignError> {
        let base = base_dir.display().to_string();
        Campaign::with_week_in(f, week, file, &crate::files::Disk::here(), &base)
    }

    /// [`Campaign::with_week`] reading the vehicle file from `files` (logical folder `base`).
    pub fn with_week_in(
        f: CampaignFile,
        week: Week,
        file: &str,
        files: &dyn FileSource,
        base: &str,
    ) -> Result<Campaign, CampaignError> {
        Campaign::with_week_budgeted(f, week, file, files, base, &PlanBudget::unlimited())
    }

    /// [`Campaign::with_week_in`] within a planning budget.
    pub fn with_week_budgeted(
        f: CampaignFile,
        week: Week,
        file: &str,
        files: &dyn FileSource,
        base: &str,
        budget: &PlanBudget,
    ) -> Result<Campaign, CampaignError> {
        let invalid = |field: &str, message: String| CampaignError::Invalid {
            file: file.to_owned(),
            field: field.to_owned(),
            message,
        };
        if f.name.trim().is_empty() {
            return Err(invalid("name", "must not be empty".into()));
        }
        let vehicle = if f.vehicle == "builtin" {
            Vehicle::pacifica_hybrid()
        } else {
            Vehicle::from_source(files, &crate::files::join(base, &f.vehicle))
                .map_err(|e| invalid("vehicle", e.to_string()))?
        };
        let grid = match &f.grid {
            None => GridSpec::thesis(),
            Some(g) => {
                let text = serde_json::to_string(g).expect("a grid file serialises");
                GridSpec::from_yaml_str(&text, "grid").map_err(|e| {
                    // The solver's message reads "grid: grid: <what>"; the field path says it,
                    // down to the grid's own field where the solver names one.
                    let field = match e.refusal() {
                        Some(r) if r.field != "grid" => format!("grid.{}", r.field),
                        _ => "grid".to_owned(),
                    };
                    invalid(&field, e.to_string().replacen("grid: grid: ", "", 1))
                })?
            }
        };
        let soc_hi = grid.grid.soc.max();
        // γ and SoC_T are checked by the scenario, as for `solve`; P_aux is the vehicle file's.
        let options = CostOptions {
            soc_terminal: f.soc_terminal_percent / 100.0,
            ..CostOptions::new(f.gamma)
        };
        let scenario =
            Scenario::new(vehicle, grid, &options).map_err(|e| scenario_error(e, file))?;
        if !(f.soc_full_percent > f.soc_terminal_percent && f.soc_full_percent <= soc_hi * 100.0) {
            return Err(invalid(
                "soc_full_percent",
                format!(
                    "{} is outside the allowed range ({}, {:.2}] (above soc_terminal_percent, within the SoC grid)",
                    f.soc_full_percent,
                    f.soc_terminal_percent,
                    soc_hi * 100.0
                ),
            ));
        }
        if !(1..=MAX_REFINE).contains(&f.refine) {
            return Err(invalid(
                "refine",
                format!(
                    "{} is outside the allowed range [1, {MAX_REFINE}] (1 = the plain solve)",
                    f.refine
                ),
            ));
        }
        if let Some(percent) = f.max_job_percent {
            crate::limits::JOB_SHARE_PERCENT
                .check("max_job_percent", percent)
                .map_err(|e| scenario_error(e, file))?;
        }
        if f.modes.is_empty() {
            return Err(invalid(
                "modes",
                "name at least one of route_by_route, grouped".into(),
            ));
        }
        // The course's size is known from the routes' lengths: checked before it is cut.
        let ds_m = scenario.grid().ds_m;
        let stages = week.cut_routes.iter().map(|r| r.length_m).sum::<f64>() / ds_m;
        if !(stages <= MAX_COURSE_STAGES as f64) {
            return Err(invalid(
                "grid.ds_m",
                format!(
                    "the week's routes cut every {ds_m} m make {stages:.0} stages; a campaign may \
                     have at most {MAX_COURSE_STAGES} (a larger ds_m or a shorter week)"
                ),
            ));
        }
        budget.check(file, "week", "cutting the week into stages")?;
        let (course, joins) = week.course(ds_m).map_err(|e| CampaignError::Infeasible {
            what: format!("week {}", week.name),
            reason: e.to_string(),
        })?;
        budget.check(file, "charging", "drawing the charging variations")?;
        let variations = charging::variations(&f.charging, &week, file)?;
        let sample = if f.outputs.sample {
            charging::sample(&week)
        } else {
            None
        };
        if variations.is_empty() && sample.is_none() {
            return Err(invalid(
                "charging",
                "no variations: give charging.realistic or charging.extended".into(),
            ));
        }
        let settings_key = plan::settings_key(&scenario, f.soc_full_percent / 100.0, f.refine);
        budget.check(file, "week", "keying the week's routes")?;
        let route_keys = (0..week.routes.len())
            .map(|r| plan::course_key(&course.slice(joins[r], joins[r + 1])))
            .collect();
        Ok(Campaign {
            source: file.to_owned(),
            soc_full: f.soc_full_percent / 100.0,
            file: f,
            scenario,
            week,
            course,
            joins,
            variations,
            sample,
            settings_key,
            route_keys,
        })
    }

    pub fn modes(&self) -> &[Mode] {
        &self.file.modes
    }

    /// Stages of routes `start..end`.
    pub fn stages(&self, start: usize, end: usize) -> u64 {
        (self.joins[end] - self.joins[start]) as u64
    }
}

/// A scenario's range error in the campaign file's terms: its field path, SoC in percent.
fn scenario_error(e: OutOfRange, file: &str) -> CampaignError {
    let (field, value, allowed) = match e.field {
        "soc_terminal" => (
            "soc_terminal_percent",
            e.value * 100.0,
            format!(
                "[{:.2}, {:.2}]",
                e.allowed.min * 100.0,
                e.allowed.max * 100.0
            ),
        ),
        other => (other, e.value, e.allowed.to_string()),
    };
    CampaignError::Invalid {
        file: file.to_owned(),
        field: field.to_owned(),
        message: format!("{value} is outside the allowed range {allowed}{}", e.why),
    }
}

// The crates below, under the names their modules had in `shared` (`crate::dp::...`).
use phevlab_dp as dp;
#[cfg(test)]
use phevlab_model::test_support;
use phevlab_model::{files, limits, route, vehicle};
use phevlab_plot as svg;
use phevlab_protocol as protocol;
use phevlab_protocol::units;

#[cfg(test)]
mod tests;
