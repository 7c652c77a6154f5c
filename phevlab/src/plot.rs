//! Pictures shared by the commands: "nice" axis ticks, and the trajectory figure of
//! `phevlab solve --svg` (speed against the limit, SoC, engine power and battery power along the
//! route), written by hand as standalone SVG.

use std::fmt::Write as _;

use shared::dp::TrajectoryPoint;

pub(crate) use shared::svg::{escape, Ticks};

/// One panel of the trajectory figure: its axis label, colour and the value it draws.
type Panel = (&'static str, &'static str, fn(&TrajectoryPoint) -> f64);

/// The trajectory figure: four stacked panels against distance.
pub fn trajectory_svg(title: &str, points: &[TrajectoryPoint], limit_mps: &[f64]) -> String {
    const W: f64 = 960.0;
    const PANEL_H: f64 = 170.0;
    const LEFT: f64 = 80.0;
    const RIGHT: f64 = 20.0;
    const TOP: f64 = 50.0;
    const GAP: f64 = 40.0;
    let plot_w = W - LEFT - RIGHT;
    let inner_h = PANEL_H - GAP;
    let panels: [Panel; 4] = [
        ("speed [m/s] (grey: limit)", "#1f77b4", |p| p.v_mps),
        ("SoC [%]", "#2ca02c", |p| 100.0 * p.soc),
        ("engine power [kW]", "#d62728", |p| p.p_ice_w / 1e3),
        ("battery power [kW]", "#9467bd", |p| p.p_batt_w / 1e3),
    ];
    let height = TOP + PANEL_H * panels.len() as f64 + 30.0;
    let s_max = points.last().map_or(1.0, |p| p.s_m).max(1.0);
    let xt = Ticks::new(0.0, s_max);
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{height}" viewBox="0 0 {W} {height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(out, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        out,
        r#"<text x="{LEFT}" y="24" font-size="15" font-weight="bold">{}</text>"#,
        escape(title)
    );
    let x_of = |s: f64| LEFT + xt.frac(s) * plot_w;
    for (k, (label, colour, value)) in panels.iter().enumerate() {
        let y0 = TOP + PANEL_H * k as f64;
        let mut values: Vec<f64> = points.iter().map(value).collect();
        if k == 0 {
            values.extend(limit_mps.iter().copied());
        }
        let (lo, hi) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let yt = Ticks::new(lo.min(0.0), hi);
        let y_of = |v: f64| y0 + inner_h - yt.frac(v) * inner_h;
        let _ = writeln!(
            out,
            r##"<rect x="{LEFT}" y="{y0}" width="{plot_w}" height="{inner_h}" fill="none" stroke="#888"/>"##
        );
        for v in yt.values() {
            let y = y_of(v);
            let _ = writeln!(
                out,
                r##"<line x1="{LEFT}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#eee"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
                LEFT + plot_w,
                LEFT - 6.0,
                y + 4.0,
                yt.label(v)
            );
        }
        let _ = writeln!(
            out,
            r#"<text x="16" y="{:.1}" transform="rotate(-90 16 {:.1})" text-anchor="middle">{}</text>"#,
            y0 + inner_h / 2.0,
            y0 + inner_h / 2.0,
            escape(label)
        );
        if k == 0 && !limit_mps.is_empty() {
            let ds = s_max / (limit_mps.len() - 1).max(1) as f64;
            let path: Vec<String> = limit_mps
                .iter()
                .enumerate()
                .map(|(i, v)| format!("{:.1},{:.1}", x_of(i as f64 * ds), y_of(*v)))
                .collect();
            let _ = writeln!(
                out,
                r##"<polyline class="limit" fill="none" stroke="#aaa" stroke-width="1.5" points="{}"/>"##,
                path.join(" ")
            );
        }
        let path: Vec<String> = points
            .iter()
            .map(|p| format!("{:.1},{:.1}", x_of(p.s_m), y_of(value(p))))
            .collect();
        let _ = writeln!(
            out,
            r#"<polyline class="series" fill="none" stroke="{colour}" stroke-width="1.5" points="{}"/>"#,
            path.join(" ")
        );
    }
    let y_axis = TOP + PANEL_H * (panels.len() - 1) as f64 + inner_h;
    for s in xt.values() {
        let x = x_of(s);
        let _ = writeln!(
            out,
            r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            y_axis + 16.0,
            xt.label(s)
        );
    }
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">distance [m]</text>"#,
        LEFT + plot_w / 2.0,
        y_axis + 32.0
    );
    out.push_str("</svg>\n");
    out
}
