//! The week driven by a campaign: days in order, each a list of route occurrences with where
//! they end (Table 4.1), read from a week manifest or the built-in representative week.
//!
//! Invariant: a [`Week`] has at least one day, every day at least one route, every route passed
//! route validation, and the week's course has a stop at every join.

use std::collections::HashMap;
use std::sync::Arc;

use crate::files::FileSource;

use super::budget::{self, PlanBudget};
use super::CampaignError;
use crate::dp::{Course, SolveError};
use crate::protocol::campaign::{LocationKind, WeekFile, WeekManifest};
use crate::route::Route;

/// The committed representative week (`campaigns/week/`), built into the binary so that a
/// campaign never needs SUMO or the repository.
const BUILTIN: &[(&str, &str)] = super::week_builtin::FILES;

/// One route occurrence of the week.
#[derive(Debug, Clone)]
pub struct WeekRoute {
    /// As in Table 4.3 (`H2W1`).
    pub label: String,
    /// Index of its day.
    pub day: usize,
    pub to: String,
    pub to_kind: LocationKind,
    /// Shared by every trip of the week that drives the same route file (parsed once).
    pub route: Arc<Route>,
}

#[derive(Debug, Clone)]
pub struct Day {
    pub name: String,
    pub weekend: bool,
    /// Its routes are `first..first + count` of [`Week::routes`].
    pub first: usize,
    pub count: usize,
}

#[derive(Debug, Clone)]
pub struct Week {
    pub name: String,
    pub days: Vec<Day>,
    pub routes: Vec<WeekRoute>,
    /// The whole manifest's routes: their concatenation fixes the stage length, so that the
    /// first days of a week are cut exactly as in the whole week (and share results with it).
    pub cut_routes: Vec<Arc<Route>>,
}

impl Week {
    /// The week of a campaign's `week` section; a manifest and its route files are read from
    /// `files`, relative to the logical folder `base` of the campaign file.
    pub fn load(
        spec: &WeekFile,
        file: &str,
        files: &dyn FileSource,
        base: &str,
    ) -> Result<Week, CampaignError> {
        Week::load_budgeted(spec, file, files, base, &PlanBudget::unlimited())
    }

    /// [`Week::load`] within a planning budget.
    pub fn load_budgeted(
        spec: &WeekFile,
        file: &str,
        files: &dyn FileSource,
        base: &str,
        budget: &PlanBudget,
    ) -> Result<Week, CampaignError> {
        let invalid = |field: &str, message: String| CampaignError::Invalid {
            file: file.to_owned(),
            field: field.to_owned(),
            message,
        };
        let week = if spec.routes == "representative" {
            let read = |name: &str| {
                BUILTIN
                    .iter()
                    .find(|(n, _)| *n == name)
                    .map(|(_, text)| (*text).to_owned())
                    .ok_or_else(|| {
                        invalid(
                            "week.routes",
                            format!("built-in week file {name} is missing"),
                        )
                    })
            };
            Week::from_manifest_budgeted(
                &read("week.yaml")?,
                "campaigns/week/week.yaml (built in)",
                &read,
                budget,
            )?
        } else {
            let path = crate::files::join(base, &spec.routes);
            let dir = crate::files::parent(&path).to_owned();
            let text = files.read(&path).map_err(|source| CampaignError::Io {
                file: path.clone(),
                source,
            })?;
            let read = |name: &str| {
                let p = crate::files::join(&dir, name);
                files
                    .read(&p)
                    .map_err(|source| CampaignError::Io { file: p, source })
            };
            Week::from_manifest_budgeted(&text, &path, &read, budget)?
        };
        match spec.days {
            None => Ok(week),
            Some(d) if (1..=week.days.len()).contains(&d) => Ok(week.first_days(d)),
            Some(d) => Err(invalid(
                "week.days",
                format!(
                    "{d} is outside the allowed range [1, {}] (the week's days)",
                    week.days.len()
                ),
            )),
        }
    }

    /// Reads a manifest; `read` returns a route file's text by its name in the manifest.
    pub fn from_manifest(
        text: &str,
        file: &str,
        read: &dyn Fn(&str) -> Result<String, CampaignError>,
    ) -> Result<Week, CampaignError> {
        Week::from_manifest_budgeted(text, file, read, &PlanBudget::unlimited())
    }

    /// [`Week::from_manifest`] within a planning budget. Each route file is read and parsed
    /// once however many trips drive it, and the trips, and the segments they bring to the
    /// week, are counted against their limits before the week holds them.
    pub fn from_manifest_budgeted(
        text: &str,
        file: &str,
        read: &dyn Fn(&str) -> Result<String, CampaignError>,
        budget: &PlanBudget,
    ) -> Result<Week, CampaignError> {
        let m: WeekManifest = serde_saphyr::from_str(text).map_err(|e| CampaignError::Parse {
            file: file.to_owned(),
            message: e.to_string(),
        })?;
        let invalid = |field: String, message: String| CampaignError::Invalid {
            file: file.to_owned(),
            field,
            message,
        };
        if m.days.is_empty() {
            return Err(invalid(
                "days".into(),
                "a week needs at least one day".into(),
            ));
        }
        let trips: usize = m.days.iter().map(|d| d.trips.len()).sum();
        if trips > budget::MAX_WEEK_TRIPS {
            return Err(budget::too_many(
                file,
                "days",
                trips,
                budget::MAX_WEEK_TRIPS,
                "trips in the week",
            ));
        }
        let mut parsed: HashMap<&str, Arc<Route>> = HashMap::new();
        let mut points = 0usize;
        let mut days = Vec::new();
        let mut routes = Vec::new();
        for (d, day) in m.days.iter().enumerate() {
            if day.trips.is_empty() {
                return Err(invalid(
                    format!("days[{d}].trips"),
                    "a day needs at least one trip".into(),
                ));
            }
            days.push(Day {
                name: day.name.clone(),
                weekend: day.weekend,
                first: routes.len(),
                count: day.trips.len(),
            });
            for (t, trip) in day.trips.iter().enumerate() {
                let field = format!("days[{d}].trips[{t}].route");
                budget.check(file, &field, "reading the week's routes")?;
                let route = match parsed.get(trip.route.as_str()) {
                    Some(r) => Arc::clone(r),
                    None => {
                        let text = read(&trip.route)?;
                        let r = Route::from_yaml_str(&text, &trip.route)
                            .map_err(|e| invalid(field.clone(), e.to_string()))?;
                        let r = Arc::new(r);
                        parsed.insert(&trip.route, Arc::clone(&r));
                        r
                    }
                };
                points = points.saturating_add(
                    route.speed_limits.len() + route.stops.len() + route.grade.len(),
                );
                if points > budget::MAX_WEEK_POINTS {
                    return Err(budget::too_many(
                        file,
                        &field,
                        format!("{points} (and more)"),
                        budget::MAX_WEEK_POINTS,
                        "speed-limit segments, stops and grade points over the week's trips",
                    ));
                }
                routes.push(WeekRoute {
                    label: trip.label.clone(),
                    day: d,
                    to: trip.to.clone(),
                    to_kind: trip.to_kind,
                    route,
                });
            }
        }
        let cut_routes = routes.iter().map(|r| Arc::clone(&r.route)).collect();
        Ok(Week {
            name: m.name,
            days,
            routes,
            cut_routes,
        })
    }

    /// The first `n` days.
    pub fn first_days(mut self, n: usize) -> Week {
        self.days.truncate(n);
        let end = self.days.last().map_or(0, |d| d.first + d.count);
        self.routes.truncate(end);
        self.name = format!("{} (first {n} days)", self.name);
        self
    }

    pub fn length_m(&self) -> f64 {
        self.routes.iter().map(|r| r.route.length_m).sum()
    }

    /// The week cut into stages of about `ds_m` as one course (a stop at every join), and the
    /// node where each route starts, plus the last node. The cut is the whole manifest's
    /// ([`Week::cut_routes`]), sliced to the routes driven.
    pub fn course(&self, ds_m: f64) -> Result<(Course, Vec<usize>), SolveError> {
        let parts = &self.cut_routes;
        let length_m: f64 = parts.iter().map(|r| r.length_m).sum();
        let stages = length_m / ds_m;
        if !(stages <= budget::MAX_COURSE_STAGES as f64) {
            return Err(SolveError::grid(
                "ds_m",
                format!(
                    "the week's {:.0} km cut every {ds_m} m (grid.ds_m) is {stages:.0} stages; \
                     at most {} (a larger ds_m or a shorter week)",
                    length_m / 1e3,
                    budget::MAX_COURSE_STAGES
                ),
            ));
        }
        let route = Route::concat(&self.name, parts);
        let course = Course::from_route(&route, ds_m)?;
        let mut joins = Vec::with_capacity(parts.len() + 1);
        let mut s = 0.0;
        joins.push(0);
        for part in parts {
            s += part.length_m;
            joins.push((s / course.ds_m).round() as usize);
        }
        *joins.last_mut().expect("at least one route") = course.n_stages();
        joins.truncate(self.routes.len() + 1);
        let n = *joins.last().expect("at least one route");
        let course = if n == course.n_stages() {
            course
        } else {
            course.slice(0, n)
        };
        for (r, w) in joins.windows(2).enumerate() {
            if w[1] < w[0] + 2 {
                return Err(SolveError::route(
                    "route",
                    format!("{}: shorter than two stages", self.routes[r].label),
                ));
            }
        }
        Ok((course, joins))
    }
}
