//! What an error of this library is about, for callers that sort errors rather than only print
//! them: the Python binding raises one exception class per [`FaultKind`] and puts the field path
//! and the allowed range on it. [`classify`] walks the error's source chain through this
//! library's error types; [`message`] is the text the command line prints (the error and its
//! causes, a cause the text already holds left out). The message itself is never rewritten, so a
//! user reads the same words from the command line and from Python.
//!
//! Guarantee: every error type of this library's public functions is classified by its
//! variant, not its text; only the allowed range of a vehicle-file or campaign field, which those
//! errors hold inside their message, is read back from the text ([`allowed_range`]).

use std::error::Error;

use shared::campaign::CampaignError;
use shared::cycle::CycleError;
use shared::diagnose::recording::RecordingError;
use shared::diagnose::DiagnoseError;
use shared::dp::studies::StudyError;
use shared::dp::SolveError;
use shared::grid::GridError;
use shared::limits::{OutOfRange, AUX_POWER_W};
use shared::route::RouteError;
use shared::sim::SimError;
use shared::vehicle::VehicleError;

/// What kind of fault an error is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// A value out of range, an unknown name, a field that does not fit: the input is wrong
    /// where `field` says.
    InvalidInput,
    /// Text that is not the format it should be (YAML or CSV syntax, a missing column); the
    /// message names the line (and column).
    Parse,
    /// A file that cannot be read or written.
    File,
    /// A well-formed problem without a feasible answer (a start SoC from which the end cannot
    /// be reached, a route the driver cannot finish).
    Infeasible,
    /// Anything else.
    Other,
}

/// An error's kind, the field it names (a path such as `body.mass`, `speed_mps[3]`, `gamma`)
/// and the allowed range it states (`[0, 1]`, `(0, 2] s`), where it has them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fault {
    pub kind: FaultKind,
    pub field: Option<String>,
    pub range: Option<String>,
}

impl Fault {
    fn of(kind: FaultKind) -> Fault {
        Fault {
            kind,
            field: None,
            range: None,
        }
    }
    fn invalid(field: impl Into<String>, range: Option<String>) -> Fault {
        Fault {
            kind: FaultKind::InvalidInput,
            field: Some(field.into()),
            range,
        }
    }
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message already
/// holds (library errors often quote their source): what the command line prints after `error:`.
pub fn message(err: &(dyn Error + 'static)) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(cause) = source {
        let part = cause.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        source = cause.source();
    }
    text
}

/// The allowed interval a message states after "allowed" (or "allowed range"): the bracketed
/// interval and the unit after it, e.g. `[300, 20000] kg` from "value 3 kg is out of range;
/// allowed [300, 20000] kg (= …)".
pub fn allowed_range(message: &str) -> Option<String> {
    let at = message.find("allowed ")?;
    let rest = message[at + "allowed ".len()..].trim_start();
    let rest = rest.strip_prefix("range ").unwrap_or(rest).trim_start();
    if !rest.starts_with(['[', '(']) {
        return None;
    }
    let close = rest.find(']')? + 1;
    let unit: String = rest[close..]
        .chars()
        .take_while(|c| !matches!(c, ';' | ',' | '(' | '\n'))
        .collect();
    let unit = unit.trim();
    Some(if unit.is_empty() {
        rest[..close].to_owned()
    } else {
        format!("{} {unit}", &rest[..close])
    })
}

/// The kind, field and range of `err`, from the first error of this library found along its
/// source chain (an error it does not know is [`FaultKind::Other`]).
pub fn classify(err: &(dyn Error + 'static)) -> Fault {
    let mut current: Option<&(dyn Error + 'static)> = Some(err);
    while let Some(e) = current {
        if let Some(fault) = classify_one(e) {
            return fault;
        }
        current = e.source();
    }
    Fault::of(FaultKind::Other)
}

fn classify_one(e: &(dyn Error + 'static)) -> Option<Fault> {
    if let Some(e) = e.downcast_ref::<OutOfRange>() {
        return Some(out_of_range(e));
    }
    if let Some(e) = e.downcast_ref::<SimError>() {
        return Some(sim(e));
    }
    if let Some(e) = e.downcast_ref::<SolveError>() {
        return Some(solve(e));
    }
    if let Some(e) = e.downcast_ref::<StudyError>() {
        return Some(match e {
            StudyError::Solve { source, .. } => solve(source),
            StudyError::Settings(_) => Fault::of(FaultKind::InvalidInput),
            StudyError::Range(r) => out_of_range(r),
            StudyError::Baseline(s) => sim(s),
        });
    }
    if let Some(e) = e.downcast_ref::<VehicleError>() {
        return Some(match e {
            VehicleError::Io { .. } => Fault::of(FaultKind::File),
            VehicleError::Parse { .. } => Fault::of(FaultKind::Parse),
            VehicleError::Field { field, message, .. } => {
                Fault::invalid(field.clone(), allowed_range(message))
            }
        });
    }
    if let Some(e) = e.downcast_ref::<CycleError>() {
        return Some(cycle(e));
    }
    if let Some(e) = e.downcast_ref::<RouteError>() {
        return Some(match e {
            RouteError::Io { .. } => Fault::of(FaultKind::File),
            RouteError::Parse { .. } => Fault::of(FaultKind::Parse),
            RouteError::Invalid {
                location, message, ..
            } => Fault::invalid(location.clone(), allowed_range(message)),
            RouteError::Argument { what, message } => {
                Fault::invalid(what.clone(), allowed_range(message))
            }
        });
    }
    if let Some(e) = e.downcast_ref::<GridError>() {
        return Some(match e {
            GridError::Io { .. } => Fault::of(FaultKind::File),
            GridError::Csv { .. } => Fault::of(FaultKind::Parse),
            GridError::TooShort { what, .. }
            | GridError::NotFinite { what, .. }
            | GridError::NotIncreasing { what, .. }
            | GridError::Shape { what, .. } => Fault::invalid(what.clone(), None),
        });
    }
    if let Some(e) = e.downcast_ref::<CampaignError>() {
        return Some(match e {
            CampaignError::Io { .. } | CampaignError::Write { .. } => Fault::of(FaultKind::File),
            CampaignError::Parse { .. } => Fault::of(FaultKind::Parse),
            CampaignError::Invalid { field, message, .. } => {
                Fault::invalid(field.clone(), allowed_range(message))
            }
            CampaignError::Infeasible { .. } => Fault::of(FaultKind::Infeasible),
            CampaignError::Solve(_) | CampaignError::Results(_) => Fault::of(FaultKind::Other),
        });
    }
    if let Some(e) = e.downcast_ref::<DiagnoseError>() {
        return Some(match e {
            DiagnoseError::NoCalibration => Fault::invalid("calibrate", None),
            DiagnoseError::Recording(r) => recording(r),
            DiagnoseError::HeldOutIsCalibration { .. } => Fault::invalid("validate", None),
            DiagnoseError::StepMismatch { .. } | DiagnoseError::TooShortToSplit { .. } => {
                Fault::of(FaultKind::InvalidInput)
            }
        });
    }
    if let Some(e) = e.downcast_ref::<RecordingError>() {
        return Some(recording(e));
    }
    if e.downcast_ref::<std::io::Error>().is_some() {
        return Some(Fault::of(FaultKind::File));
    }
    None
}

fn out_of_range(e: &OutOfRange) -> Fault {
    Fault::invalid(e.field, Some(e.allowed.to_string()))
}

fn window(floor: f64, top: f64) -> Option<String> {
    Some(format!("[{floor:.4}, {top:.4}]"))
}

fn sim(e: &SimError) -> Fault {
    match e {
        SimError::InitialSoc { .. } => Fault::invalid("soc0", Some("[0, 1]".into())),
        SimError::TimeStep { .. } => Fault::invalid("dt_s", Some("(0, 10] s".into())),
        SimError::AuxPower { .. } => Fault::invalid("aux_power_w", Some(AUX_POWER_W.to_string())),
        SimError::OutsideWindow {
            field,
            soc_min,
            soc_max,
            ..
        } => Fault::invalid(field.trim_start_matches('-'), window(*soc_min, *soc_max)),
        SimError::Range(r) => out_of_range(r),
        SimError::RouteNotFinished { .. } => Fault::of(FaultKind::Infeasible),
    }
}

fn solve(e: &SolveError) -> Fault {
    match e {
        SolveError::InitialSoc { floor, top, .. } => Fault::invalid("soc0", window(*floor, *top)),
        // The field and range the solver states, never read back from its message.
        SolveError::Grid(r) => Fault::invalid(format!("grid.{}", r.field), range_of(r)),
        SolveError::Route(r) => Fault::invalid("route", range_of(r)),
        SolveError::Settings(r) => Fault::invalid(r.field.clone(), range_of(r)),
        SolveError::Infeasible(_) => Fault::of(FaultKind::Infeasible),
    }
}

fn range_of(r: &shared::dp::Refusal) -> Option<String> {
    r.allowed.map(|a| a.to_string())
}

fn cycle(e: &CycleError) -> Fault {
    match e {
        CycleError::Io { .. } | CycleError::MissingDir { .. } => Fault::of(FaultKind::File),
        CycleError::Header { .. }
        | CycleError::Csv { .. }
        | CycleError::FieldCount { .. }
        | CycleError::NotANumber { .. } => Fault::of(FaultKind::Parse),
        CycleError::OutOfRange {
            column, allowed, ..
        } => Fault::invalid(column.clone(), Some(allowed.clone())),
        CycleError::Sample { field, allowed, .. } => {
            Fault::invalid(field.clone(), Some(allowed.clone()))
        }
        CycleError::NotIncreasing { .. } => Fault::invalid("time_s", None),
        CycleError::TooShort { .. } => Fault::of(FaultKind::InvalidInput),
        CycleError::UnknownName { .. } => Fault::invalid("cycle", None),
    }
}

fn recording(e: &RecordingError) -> Fault {
    match e {
        RecordingError::Io { .. } => Fault::of(FaultKind::File),
        other => Fault {
            kind: FaultKind::Parse,
            field: None,
            range: allowed_range(&other.to_string()),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(
        err: &(dyn Error + 'static),
        kind: FaultKind,
        field: Option<&str>,
        range: Option<&str>,
    ) {
        let fault = classify(err);
        assert_eq!(fault.kind, kind, "{err}");
        assert_eq!(fault.field.as_deref(), field, "{err}");
        assert_eq!(fault.range.as_deref(), range, "{err}");
    }

    #[test]
    fn an_allowed_range_is_read_with_its_unit_and_without_what_follows() {
        for (message, expected) in [
            (
                "value 3 kg is out of range; allowed [300, 20000] kg (= [0.3, 20] t)",
                Some("[300, 20000] kg"),
            ),
            (
                "value NaN is not finite; allowed range (0, 5] m",
                Some("(0, 5] m"),
            ),
            (
                "12 is outside the allowed range [1, 20] (1 = the plain solve)",
                Some("[1, 20]"),
            ),
            ("gamma: 2 is out of range; allowed [0, 1]", Some("[0, 1]")),
            ("must not be empty", None),
        ] {
            assert_eq!(allowed_range(message).as_deref(), expected, "{message}");
        }
    }

    #[test]
    fn a_setting_out_of_range_names_its_field_and_range() {
        let err = shared::limits::GAMMA.check("gamma", 2.0).unwrap_err();
        check(&err, FaultKind::InvalidInput, Some("gamma"), Some("[0, 1]"));
        let err = SimError::from(
            shared::limits::SIM_TIME_STEP_S
                .check("dt_s", 5.0)
                .unwrap_err(),
        );
        check(
            &err,
            FaultKind::InvalidInput,
            Some("dt_s"),
            Some("(0, 2] s"),
        );
    }

    #[test]
    fn a_start_outside_the_battery_window_names_soc0_and_the_window() {
        let vehicle = shared::vehicle::Vehicle::pacifica_hybrid();
        let err = shared::sim::check_initial_soc(&vehicle, "--soc0", 0.1).unwrap_err();
        check(
            &err,
            FaultKind::InvalidInput,
            Some("soc0"),
            Some("[0.2583, 0.9500]"),
        );
        assert!(
            err.to_string().starts_with("--soc0 0.1 lies outside"),
            "{err}"
        );
    }

    #[test]
    fn a_vehicle_field_out_of_range_names_its_path_and_range() {
        let vehicle = shared::vehicle::Vehicle::pacifica_hybrid();
        let err = vehicle.with_mass_kg(5.0).unwrap_err();
        check(
            &err,
            FaultKind::InvalidInput,
            Some("body.mass"),
            Some("[300, 20000] kg"),
        );
    }

    #[test]
    fn a_bad_cycle_sample_names_its_index_and_a_missing_file_is_a_file_fault() {
        let err = shared::cycle::Cycle::from_speeds("c", &[0.0, -1.0], 1.0).unwrap_err();
        check(
            &err,
            FaultKind::InvalidInput,
            Some("speed_mps[1]"),
            Some("[0, 100] m/s"),
        );
        let err = shared::route::Route::from_file(std::path::Path::new("/nonexistent/r.yaml"))
            .unwrap_err();
        check(&err, FaultKind::File, None, None);
    }

    #[test]
    fn the_message_joins_causes_the_text_does_not_already_hold() {
        let err = StudyError::Solve {
            gamma: 0.4,
            soc0: 0.3,
            source: SolveError::Infeasible("no way".into()),
        };
        assert_eq!(message(&err), "γ = 0.4, SoC0 = 0.3: infeasible: no way");
        check(&err, FaultKind::Infeasible, None, None);
    }
}
