//! The Pareto-front picture of `phevlab pareto --svg`, written by hand: three panels (total
//! energy, fuel, battery energy against travel time, as Figs. 3.7/3.12/3.17), one polyline per
//! initial SoC, one labelled point per γ.
//!
//! Guarantee: a well-formed standalone SVG document; every point is a `<circle class="point">`
//! carrying `data-panel`, `data-soc0` and `data-gamma`, so scripts and tests can count them.

use std::fmt::Write as _;

use shared::dp::studies::{Front, ParetoPoint};

use crate::plot::{escape, Ticks};

const PANEL_W: f64 = 500.0;
const PANEL_H: f64 = 440.0;
const MARGIN_LEFT: f64 = 70.0;
const MARGIN_RIGHT: f64 = 20.0;
const MARGIN_TOP: f64 = 70.0;
/// Below the plot: tick labels and the axis label.
const MARGIN_BOTTOM: f64 = 50.0;
const PLOT_W: f64 = PANEL_W - MARGIN_LEFT - MARGIN_RIGHT;
const PLOT_H: f64 = PANEL_H - MARGIN_TOP - MARGIN_BOTTOM;
const COLOURS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf",
];

struct Panel {
    id: &'static str,
    title: &'static str,
    y_label: &'static str,
    value: fn(&ParetoPoint) -> f64,
}

const PANELS: [Panel; 3] = [
    Panel {
        id: "total_energy",
        title: "Total energy (Eq. 2.37)",
        y_label: "total energy [MJ]",
        value: |p| p.total_mj,
    },
    Panel {
        id: "fuel",
        title: "Fuel (Fig. 3.17)",
        y_label: "fuel [g]",
        value: |p| p.fuel_g,
    },
    Panel {
        id: "battery",
        title: "Battery energy (Figs. 3.7, 3.12)",
        y_label: "battery energy [kWh]",
        value: |p| p.battery_kwh,
    },
];

/// Boxes (x, y, w, h) of labels already placed in a panel, to keep γ labels from overlapping
/// each other and inside the plot's frame.
struct Placed {
    frame: (f64, f64, f64, f64),
    boxes: Vec<(f64, f64, f64, f64)>,
}

impl Placed {
    fn free(&self, b: (f64, f64, f64, f64)) -> bool {
        let f = self.frame;
        let inside = b.0 >= f.0 && b.1 >= f.1 && b.0 + b.2 <= f.0 + f.2 && b.1 + b.3 <= f.1 + f.3;
        inside
            && self.boxes.iter().all(|o| {
                b.0 + b.2 <= o.0 || o.0 + o.2 <= b.0 || b.1 + b.3 <= o.1 || o.1 + o.3 <= b.1
            })
    }
    /// Picks a spot near (x, y) for a label `text` wide: next to the point, else a little further
    /// out (the caller then draws a leader line); None when the neighbourhood is full.
    fn place(&mut self, x: f64, y: f64, text: &str) -> Option<(f64, f64, bool)> {
        let w = 6.2 * text.len() as f64 + 2.0;
        let h = 11.0;
        let near = [
            (5.0, -5.0),
            (5.0, 13.0),
            (-5.0 - w, -5.0),
            (-5.0 - w, 13.0),
            (-w / 2.0, -9.0),
            (-w / 2.0, 19.0),
        ];
        let far = [
            (-w / 2.0, -24.0),
            (-w / 2.0, 34.0),
            (18.0, 4.0),
            (-18.0 - w, 4.0),
            (14.0, -16.0),
            (14.0, 26.0),
            (-14.0 - w, -16.0),
            (-14.0 - w, 26.0),
        ];
        for (i, (dx, dy)) in near.iter().chain(far.iter()).enumerate() {
            let (lx, ly) = (x + dx, y + dy);
            let b = (lx, ly - h + 2.0, w, h);
            if self.free(b) {
                self.boxes.push(b);
                return Some((lx, ly, i >= near.len()));
            }
        }
        None
    }
}

/// The document for `fronts` of `route`.
pub fn pareto_svg(route: &str, fronts: &[Front]) -> String {
    let width = PANEL_W * PANELS.len() as f64;
    let height = PANEL_H + 40.0;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="Helvetica, Arial, sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        out,
        r#"<rect x="0" y="0" width="{width:.0}" height="{height:.0}" fill="white"/>"#
    );
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="24" text-anchor="middle" font-size="16" font-weight="bold">DP Pareto fronts, {}: travel time vs energy, γ labelled (0 = time only, 1 = energy only)</text>"#,
        width / 2.0,
        escape(route)
    );
    let all: Vec<&ParetoPoint> = fronts.iter().flat_map(|f| f.points.iter()).collect();
    let x_ticks = Ticks::new(
        all.iter()
            .map(|p| p.travel_time_s)
            .fold(f64::INFINITY, f64::min),
        all.iter()
            .map(|p| p.travel_time_s)
            .fold(f64::NEG_INFINITY, f64::max),
    );
    for (i, panel) in PANELS.iter().enumerate() {
        let ox = i as f64 * PANEL_W + MARGIN_LEFT;
        let oy = MARGIN_TOP;
        let ys: Vec<f64> = all.iter().map(|p| (panel.value)(p)).collect();
        let y_ticks = Ticks::new(
            ys.iter().copied().fold(f64::INFINITY, f64::min),
            ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        let px = |v: f64| ox + x_ticks.frac(v) * PLOT_W;
        let py = |v: f64| oy + (1.0 - y_ticks.frac(v)) * PLOT_H;
        let _ = writeln!(out, r#"<g class="panel" id="{}">"#, panel.id);
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="14">{}</text>"#,
            ox + PLOT_W / 2.0,
            oy - 14.0,
            escape(panel.title)
        );
        // Grid and ticks.
        for v in x_ticks.values() {
            let x = px(v);
            let _ = writeln!(
                out,
                r##"<line x1="{x:.1}" y1="{oy:.1}" x2="{x:.1}" y2="{:.1}" stroke="#e5e5e5"/>"##,
                oy + PLOT_H
            );
            let _ = writeln!(
                out,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#333"/>"##,
                oy + PLOT_H,
                oy + PLOT_H + 5.0
            );
            let _ = writeln!(
                out,
                r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                oy + PLOT_H + 18.0,
                x_ticks.label(v)
            );
        }
        for v in y_ticks.values() {
            let y = py(v);
            let _ = writeln!(
                out,
                r##"<line x1="{ox:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e5e5e5"/>"##,
                ox + PLOT_W
            );
            let _ = writeln!(
                out,
                r##"<line x1="{:.1}" y1="{y:.1}" x2="{ox:.1}" y2="{y:.1}" stroke="#333"/>"##,
                ox - 5.0
            );
            let _ = writeln!(
                out,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
                ox - 8.0,
                y + 4.0,
                y_ticks.label(v)
            );
        }
        let _ = writeln!(
            out,
            r##"<rect x="{ox:.1}" y="{oy:.1}" width="{PLOT_W:.1}" height="{PLOT_H:.1}" fill="none" stroke="#333"/>"##
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">travel time [s]</text>"#,
            ox + PLOT_W / 2.0,
            oy + PLOT_H + 38.0
        );
        let (lx, ly) = (ox - 52.0, oy + PLOT_H / 2.0);
        let _ = writeln!(
            out,
            r#"<text x="{lx:.1}" y="{ly:.1}" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"#,
            escape(panel.y_label)
        );
        // Fronts.
        let mut placed = Placed {
            frame: (ox, oy, PLOT_W, PLOT_H),
            boxes: Vec::new(),
        };
        for (f, front) in fronts.iter().enumerate() {
            let colour = COLOURS[f % COLOURS.len()];
            let points: String = front
                .points
                .iter()
                .map(|p| format!("{:.1},{:.1} ", px(p.travel_time_s), py((panel.value)(p))))
                .collect();
            let _ = writeln!(
                out,
                r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="1.5" opacity="0.7"/>"#,
                points.trim_end()
            );
            for p in &front.points {
                let (x, y) = (px(p.travel_time_s), py((panel.value)(p)));
                let _ = writeln!(
                    out,
                    r#"<circle class="point" data-panel="{}" data-soc0="{}" data-gamma="{}" cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{colour}"><title>SoC0 {:.0} %, γ {}: {:.1} s, {:.1} g, {:.3} kWh, {:.2} MJ</title></circle>"#,
                    panel.id,
                    front.soc0,
                    p.gamma,
                    100.0 * front.soc0,
                    p.gamma,
                    p.travel_time_s,
                    p.fuel_g,
                    p.battery_kwh,
                    p.total_mj
                );
            }
        }
        // Labels after all points, so that they avoid each other front by front.
        for (f, front) in fronts.iter().enumerate() {
            let colour = COLOURS[f % COLOURS.len()];
            for p in &front.points {
                let text = format!("{}", p.gamma);
                let (x0, y0) = (px(p.travel_time_s), py((panel.value)(p)));
                if let Some((x, y, leader)) = placed.place(x0, y0, &text) {
                    if leader {
                        let (xl, yl) = (x + 3.1 * text.len() as f64, y - 4.0);
                        let _ = writeln!(
                            out,
                            r#"<line x1="{x0:.1}" y1="{y0:.1}" x2="{xl:.1}" y2="{yl:.1}" stroke="{colour}" stroke-width="0.6" opacity="0.8"/>"#
                        );
                    }
                    let _ = writeln!(
                        out,
                        r#"<text x="{x:.1}" y="{y:.1}" font-size="10" fill="{colour}">{text}</text>"#
                    );
                }
            }
        }
        let _ = writeln!(out, "</g>");
    }
    // Legend.
    let legend_y = PANEL_H + 12.0;
    let mut x = MARGIN_LEFT;
    for (f, front) in fronts.iter().enumerate() {
        let colour = COLOURS[f % COLOURS.len()];
        let _ = writeln!(
            out,
            r#"<circle cx="{:.1}" cy="{:.1}" r="4" fill="{colour}"/>"#,
            x,
            legend_y - 4.0
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{legend_y:.1}">SoC0 = {:.0} %</text>"#,
            x + 9.0,
            100.0 * front.soc0
        );
        x += 120.0;
    }
    let _ = writeln!(
        out,
        r##"<text x="{:.1}" y="{legend_y:.1}" text-anchor="end" fill="#555">points: DP optima for each γ; polylines join them in γ order</text>"##,
        width - MARGIN_RIGHT
    );
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(min: f64, max: f64, expected: (f64, f64, f64)) {
        let t = Ticks::new(min, max);
        assert!(
            (t.lo - expected.0).abs() < 1e-9
                && (t.hi - expected.1).abs() < 1e-9
                && (t.step - expected.2).abs() < 1e-9,
            "{min}..{max}: {t:?}"
        );
    }

    #[test]
    fn ticks_are_nice_and_cover_the_data() {
        check(582.0, 774.0, (550.0, 800.0, 50.0));
        check(0.0, 694.2, (0.0, 800.0, 200.0));
        check(-0.17, 1.8, (-0.5, 2.0, 0.5));
        check(0.0, 0.0, (-1.0, 1.0, 0.5));
    }
}
