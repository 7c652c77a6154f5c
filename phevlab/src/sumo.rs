//! Import of a SUMO run (a `.net.xml` network and the `--fcd-output` of one vehicle driven
//! through it) as a distance-indexed route, the way thesis §4.2.1 converts its SUMO routes.
//!
//! Guarantees: the route's distance is the distance driven: Σ speed·Δt over the time steps, exact
//! for SUMO's default (Euler) position update, plus the rest of the last lane; the speed limit
//! at a distance is the allowed speed of the lane the vehicle was on there (lane boundaries are
//! placed exactly, at odometer − lane position); every place where the vehicle came to rest
//! (speed below [`STOP_SPEED_MPS`]) becomes a stop sign with no dwell (§4.2.1: "all stops in the
//! route are treated as stop signs"; the time waited is not part of the DP's problem); the
//! result passes [`Route::from_parsed`]'s validation.

use std::collections::HashMap;

use shared::protocol::route_file::{RouteFile, SpeedLimitFile, StopFile, StopKindFile};
use shared::route::{Route, RouteError};

/// Below this speed the vehicle counts as standing.
pub const STOP_SPEED_MPS: f64 = 0.1;
/// Stops closer than this to the previous one (or to the start) are one stop.
const MIN_STOP_GAP_M: f64 = 30.0;
/// Speed-limit pieces shorter than this (junction-internal lanes) take the limit around them.
const MIN_LIMIT_PIECE_M: f64 = 25.0;

fn parse_err(file: &str, message: String) -> RouteError {
    RouteError::Parse {
        file: file.to_owned(),
        message,
    }
}

fn attr_f64(node: roxmltree::Node, name: &str, file: &str) -> Result<f64, RouteError> {
    let pos = node.document().text_pos_at(node.range().start);
    let text = node.attribute(name).ok_or_else(|| {
        parse_err(
            file,
            format!(
                "line {}: <{}> lacks `{name}`",
                pos.row,
                node.tag_name().name()
            ),
        )
    })?;
    text.parse::<f64>().map_err(|_| {
        parse_err(
            file,
            format!("line {}: `{name}` = {text:?} is not a number", pos.row),
        )
    })
}

/// The allowed speed (m/s) and length (m) of every lane of a network.
pub fn lane_speeds(net_xml: &str, file: &str) -> Result<HashMap<String, (f64, f64)>, RouteError> {
    let doc = roxmltree::Document::parse(net_xml).map_err(|e| parse_err(file, e.to_string()))?;
    let mut out = HashMap::new();
    for lane in doc.descendants().filter(|n| n.has_tag_name("lane")) {
        let id = lane
            .attribute("id")
            .ok_or_else(|| parse_err(file, "a <lane> without an id".into()))?;
        out.insert(
            id.to_owned(),
            (
                attr_f64(lane, "speed", file)?,
                attr_f64(lane, "length", file)?,
            ),
        );
    }
    if out.is_empty() {
        return Err(parse_err(
            file,
            "no <lane> elements: not a SUMO network".into(),
        ));
    }
    Ok(out)
}

/// The route driven by `vehicle` (or the only vehicle) in an FCD file, on network `net`.
pub fn import(
    name: &str,
    net_xml: &str,
    net_file: &str,
    fcd_xml: &str,
    fcd_file: &str,
    vehicle: Option<&str>,
) -> Result<(RouteFile, Route), RouteError> {
    let speeds = lane_speeds(net_xml, net_file)?;
    let doc =
        roxmltree::Document::parse(fcd_xml).map_err(|e| parse_err(fcd_file, e.to_string()))?;
    // (odometer, speed, lane, position on lane) per time step.
    let mut samples: Vec<(f64, f64, String, f64)> = Vec::new();
    let mut first_id: Option<&str> = None;
    let mut odometer = 0.0;
    let mut last_time: Option<f64> = None;
    for step in doc.descendants().filter(|n| n.has_tag_name("timestep")) {
        let time = attr_f64(step, "time", fcd_file)?;
        for v in step.children().filter(|n| n.has_tag_name("vehicle")) {
            let id = v.attribute("id").unwrap_or("");
            if vehicle.is_some_and(|want| want != id) {
                continue;
            }
            if vehicle.is_none() && *first_id.get_or_insert(id) != id {
                return Err(parse_err(
                    fcd_file,
                    "more than one vehicle: name the one to import".into(),
                ));
            }
            let lane = v.attribute("lane").ok_or_else(|| {
                parse_err(
                    fcd_file,
                    "a <vehicle> without `lane` (run sumo with --fcd-output.geo false)".into(),
                )
            })?;
            let speed = attr_f64(v, "speed", fcd_file)?;
            let pos = attr_f64(v, "pos", fcd_file)?;
            // Euler update: the step moved the vehicle by its new speed times the step.
            odometer = match last_time {
                None => pos,
                Some(t) => odometer + speed * (time - t),
            };
            last_time = Some(time);
            samples.push((odometer, speed, lane.to_owned(), pos));
        }
    }
    if samples.len() < 2 {
        return Err(parse_err(
            fcd_file,
            match vehicle {
                Some(v) => format!("vehicle {v:?} has fewer than two time steps"),
                None => "fewer than two vehicle time steps".into(),
            },
        ));
    }
    let start = samples[0].0 - samples[0].3;
    let (last_odo, _, last_lane, last_pos) = samples.last().expect("two samples");
    let last_lane_m = speeds.get(last_lane).map_or(*last_pos, |l| l.1);
    let length_m = last_odo + (last_lane_m - last_pos).max(0.0) - start;
    // Lane pieces: (from_m, speed).
    let mut pieces: Vec<(f64, f64)> = Vec::new();
    let mut prev_lane = "";
    for (odo, _, lane, pos) in &samples {
        if lane != prev_lane {
            let (speed, _) = *speeds.get(lane).ok_or_else(|| {
                parse_err(
                    fcd_file,
                    format!("lane {lane:?} is not in the network {net_file}"),
                )
            })?;
            let from = (odo - pos - start).max(0.0);
            pieces.push((from, speed));
            prev_lane = lane;
        }
    }
    // Junction-internal lanes are short: they take the limit of the lane before them.
    let mut limits: Vec<(f64, f64)> = Vec::new();
    for (i, &(from, speed)) in pieces.iter().enumerate() {
        let to = pieces.get(i + 1).map_or(length_m, |p| p.0);
        let short = to - from < MIN_LIMIT_PIECE_M && !limits.is_empty();
        if short {
            continue;
        }
        match limits.last() {
            Some(&(_, s)) if s == speed => {}
            _ => limits.push((if limits.is_empty() { 0.0 } else { from }, speed)),
        }
    }
    // Stops: the first sample of each standstill after having moved.
    let mut stops: Vec<f64> = Vec::new();
    let mut standing = true;
    for (odo, v, _, _) in &samples {
        let at = odo - start;
        if *v < STOP_SPEED_MPS {
            if !standing
                && at > MIN_STOP_GAP_M
                && length_m - at > MIN_STOP_GAP_M
                && stops.last().is_none_or(|s| at - s > MIN_STOP_GAP_M)
            {
                stops.push(at);
            }
            standing = true;
        } else {
            standing = false;
        }
    }
    let round = |x: f64| (x * 10.0).round() / 10.0;
    let base = |f: &str| {
        std::path::Path::new(f)
            .file_name()
            .map_or(f.to_owned(), |n| n.to_string_lossy().into_owned())
    };
    let file = RouteFile {
        name: name.to_owned(),
        description: format!(
            "Imported from SUMO: network {}, FCD {}; every standstill is a stop sign (thesis §4.2.1).",
            base(net_file),
            base(fcd_file)
        ),
        length_m: round(length_m),
        speed_limits: limits
            .iter()
            .map(|&(from, speed)| SpeedLimitFile {
                from_m: round(from),
                limit_mps: Some((speed * 1000.0).round() / 1000.0),
                limit_kmh: None,
                limit_mph: None,
            })
            .collect(),
        stops: stops
            .iter()
            .map(|&at| StopFile {
                at_m: round(at),
                kind: StopKindFile::StopSign,
                dwell_s: 0.0,
            })
            .collect(),
        grade: Vec::new(),
    };
    let route = Route::from_parsed(&file, fcd_file)?;
    Ok((file, route))
}
