//! The campaign's figures as hand-written standalone SVG (box plots per charging frequency,
//! scatter plots, the sample's traces), and their PNG rendering (resvg, pure Rust).
//!
//! Names follow the thesis (`fig5_1_energy`, ...); each figure says in its title what it shows.

use std::fmt::Write as _;

use super::outputs::{Week, WeekMetrics};
use super::{Campaign, Mode, VariationKind};
use crate::svg::{escape, Ticks};

/// One figure: a file stem and its SVG text.
#[derive(Debug, Clone)]
pub struct Figure {
    pub name: String,
    pub svg: String,
}

const W: f64 = 900.0;
const H: f64 = 520.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 30.0;
const TOP: f64 = 50.0;
const BOTTOM: f64 = 60.0;
const BLUE: &str = "#1f77b4";
const ORANGE: &str = "#d95f02";
const GREY: &str = "#555";

fn colour(mode: Mode) -> &'static str {
    match mode {
        Mode::RouteByRoute => BLUE,
        Mode::Grouped => ORANGE,
    }
}
fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::RouteByRoute => "route by route",
        Mode::Grouped => "grouped",
    }
}

/// A plot area of `h` pixels at `y0` with its axes.
struct Panel {
    y0: f64,
    h: f64,
    x: Ticks,
    y: Ticks,
}

impl Panel {
    fn px(&self, x: f64) -> f64 {
        LEFT + (x - self.x.lo) / (self.x.hi - self.x.lo) * (W - LEFT - RIGHT)
    }
    fn py(&self, y: f64) -> f64 {
        self.y0 + self.h - (y - self.y.lo) / (self.y.hi - self.y.lo) * self.h
    }
    /// Frame, grid, y ticks and label; x ticks unless `x_labels` is None (categorical axes).
    fn axes(&self, svg: &mut String, ylabel: &str, xlabel: &str, x_ticks: bool) {
        let (x0, x1) = (LEFT, W - RIGHT);
        for v in self.y.values() {
            let y = self.py(v);
            let _ = writeln!(
                svg,
                r##"<line x1="{x0}" y1="{y:.1}" x2="{x1}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" text-anchor="end" font-size="12">{}</text>"##,
                x0 - 6.0,
                y + 4.0,
                self.y.label(v)
            );
        }
        if x_ticks {
            for v in self.x.values() {
                let x = self.px(v);
                let _ = writeln!(
                    svg,
                    r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#e4e4e4"/><text x="{x:.1}" y="{:.1}" text-anchor="middle" font-size="12">{}</text>"##,
                    self.y0,
                    self.y0 + self.h,
                    self.y0 + self.h + 16.0,
                    self.x.label(v)
                );
            }
        }
        let _ = writeln!(
            svg,
            r##"<rect x="{x0}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="{GREY}"/>"##,
            self.y0,
            x1 - x0,
            self.h
        );
        let _ = writeln!(
            svg,
            r##"<text transform="translate(18,{:.1}) rotate(-90)" text-anchor="middle" font-size="13">{}</text>"##,
            self.y0 + self.h / 2.0,
            escape(ylabel)
        );
        if !xlabel.is_empty() {
            let _ = writeln!(
                svg,
                r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="13">{}</text>"##,
                (x0 + x1) / 2.0,
                self.y0 + self.h + 40.0,
                escape(xlabel)
            );
        }
    }
}

fn open(height: f64, title: &str) -> String {
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{height}" viewBox="0 0 {W} {height}" font-family="DejaVu Sans, Arial, sans-serif">"##
    );
    let _ = writeln!(svg, r##"<rect width="100%" height="100%" fill="white"/>"##);
    let _ = writeln!(
        svg,
        r##"<text x="{:.1}" y="28" text-anchor="middle" font-size="16" font-weight="bold">{}</text>"##,
        W / 2.0,
        escape(title)
    );
    svg
}

fn legend(svg: &mut String, items: &[(&str, &str)], x: f64, y: f64) {
    for (i, (name, col)) in items.iter().enumerate() {
        let yy = y + 18.0 * i as f64;
        let _ = writeln!(
            svg,
            r##"<rect x="{x:.1}" y="{:.1}" width="14" height="10" fill="{col}" fill-opacity="0.6" stroke="{col}"/><text x="{:.1}" y="{:.1}" font-size="12">{}</text>"##,
            yy - 9.0,
            x + 20.0,
            yy,
            escape(name)
        );
    }
}

/// Series of values per category (charging frequency).
struct BoxSeries<'a> {
    name: &'a str,
    colour: &'a str,
    /// (frequency, values)
    groups: Vec<(usize, Vec<f64>)>,
}

/// Box plots per frequency (whiskers at 1.5 IQR, outliers as dots), series side by side.
fn box_plot(name: &str, title: &str, ylabel: &str, series: &[BoxSeries]) -> Figure {
    let mut freqs: Vec<usize> = series
        .iter()
        .flat_map(|s| s.groups.iter().map(|g| g.0))
        .collect();
    freqs.sort_unstable();
    freqs.dedup();
    let y = Ticks::of(
        series
            .iter()
            .flat_map(|s| s.groups.iter().flat_map(|g| g.1.iter().copied())),
    );
    let panel = Panel {
        y0: TOP,
        h: H - TOP - BOTTOM,
        x: Ticks {
            lo: 0.0,
            hi: freqs.len() as f64,
            step: 1.0,
        },
        y,
    };
    let mut svg = open(H, title);
    panel.axes(&mut svg, ylabel, "charges a week", false);
    let slot = (W - LEFT - RIGHT) / freqs.len().max(1) as f64;
    let n_series = series.len().max(1) as f64;
    let width = (slot * 0.8 / n_series).min(40.0);
    for (c, f) in freqs.iter().enumerate() {
        let cx = LEFT + slot * (c as f64 + 0.5);
        let every = (freqs.len() / 20).max(1);
        if c % every == 0 {
            let _ = writeln!(
                svg,
                r##"<text x="{cx:.1}" y="{:.1}" text-anchor="middle" font-size="12">{f}</text>"##,
                panel.y0 + panel.h + 16.0
            );
        }
        for (k, s) in series.iter().enumerate() {
            let Some((_, values)) = s.groups.iter().find(|g| g.0 == *f) else {
                continue;
            };
            let Some(st) = super::metrics::quantiles(values) else {
                continue;
            };
            let x = cx + (k as f64 - (n_series - 1.0) / 2.0) * width * 1.1;
            let iqr = st.q3 - st.q1;
            let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
            let lo = finite
                .iter()
                .copied()
                .filter(|v| *v >= st.q1 - 1.5 * iqr)
                .fold(f64::INFINITY, f64::min);
            let hi = finite
                .iter()
                .copied()
                .filter(|v| *v <= st.q3 + 1.5 * iqr)
                .fold(f64::NEG_INFINITY, f64::max);
            let col = s.colour;
            let (xl, xr) = (x - width / 2.0, x + width / 2.0);
            let _ = writeln!(
                svg,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="{col}"/><line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="{col}"/>"##,
                panel.py(lo),
                panel.py(st.q1),
                panel.py(st.q3),
                panel.py(hi)
            );
            let _ = writeln!(
                svg,
                r##"<rect x="{xl:.1}" y="{:.1}" width="{width:.1}" height="{:.1}" fill="{col}" fill-opacity="0.35" stroke="{col}"/><line x1="{xl:.1}" y1="{:.1}" x2="{xr:.1}" y2="{:.1}" stroke="{col}" stroke-width="2"/>"##,
                panel.py(st.q3),
                (panel.py(st.q1) - panel.py(st.q3)).max(0.5),
                panel.py(st.median),
                panel.py(st.median)
            );
            for v in finite.iter().filter(|v| **v < lo || **v > hi) {
                let _ = writeln!(
                    svg,
                    r##"<circle cx="{x:.1}" cy="{:.1}" r="2" fill="none" stroke="{col}"/>"##,
                    panel.py(*v)
                );
            }
        }
    }
    let items: Vec<(&str, &str)> = series.iter().map(|s| (s.name, s.colour)).collect();
    legend(&mut svg, &items, W - RIGHT - 150.0, TOP + 18.0);
    svg.push_str("</svg>\n");
    Figure {
        name: name.into(),
        svg,
    }
}

struct Scatter<'a> {
    name: &'a str,
    colour: &'a str,
    points: Vec<(f64, f64)>,
}

fn scatter(name: &str, title: &str, xlabel: &str, ylabel: &str, series: &[Scatter]) -> Figure {
    let all = || series.iter().flat_map(|s| s.points.iter());
    let panel = Panel {
        y0: TOP,
        h: H - TOP - BOTTOM,
        x: Ticks::of(all().map(|p| p.0)),
        y: Ticks::of(all().map(|p| p.1)),
    };
    let mut svg = open(H, title);
    panel.axes(&mut svg, ylabel, xlabel, true);
    for s in series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                let _ = writeln!(
                    svg,
                    r##"<circle cx="{:.1}" cy="{:.1}" r="2.2" fill="{}" fill-opacity="0.45"/>"##,
                    panel.px(x),
                    panel.py(y),
                    s.colour
                );
            }
        }
    }
    let items: Vec<(&str, &str)> = series.iter().map(|s| (s.name, s.colour)).collect();
    legend(&mut svg, &items, W - RIGHT - 150.0, TOP + 18.0);
    svg.push_str("</svg>\n");
    Figure {
        name: name.into(),
        svg,
    }
}

/// Min, mean and max per frequency as lines (Fig. 5.10).
fn band(name: &str, title: &str, ylabel: &str, groups: &[(usize, Vec<f64>)]) -> Figure {
    let rows: Vec<(usize, f64, f64, f64)> = groups
        .iter()
        .filter_map(|(f, v)| super::metrics::quantiles(v).map(|s| (*f, s.min, s.mean, s.max)))
        .collect();
    let panel = Panel {
        y0: TOP,
        h: H - TOP - BOTTOM,
        x: Ticks::of(rows.iter().map(|r| r.0 as f64)),
        y: Ticks::of(rows.iter().flat_map(|r| [r.1, r.3])),
    };
    let mut svg = open(H, title);
    panel.axes(&mut svg, ylabel, "charges a week", true);
    for (k, (label, col)) in [("min", BLUE), ("mean", GREY), ("max", ORANGE)]
        .iter()
        .enumerate()
    {
        let pts: Vec<String> = rows
            .iter()
            .map(|r| {
                let y = [r.1, r.2, r.3][k];
                format!("{:.1},{:.1}", panel.px(r.0 as f64), panel.py(y))
            })
            .collect();
        let _ = writeln!(
            svg,
            r##"<polyline points="{}" fill="none" stroke="{col}" stroke-width="2"/>"##,
            pts.join(" ")
        );
        let _ = label;
    }
    legend(
        &mut svg,
        &[("min", BLUE), ("mean", GREY), ("max", ORANGE)],
        W - RIGHT - 150.0,
        TOP + 18.0,
    );
    svg.push_str("</svg>\n");
    Figure {
        name: name.into(),
        svg,
    }
}

/// Figs. 4.4/4.5: SoC, speed and cumulative energy along the sample, both modes, from `from_km`
/// to `to_km`.
fn sample_traces(
    campaign: &Campaign,
    weeks: &[Week],
    name: &str,
    title: &str,
    window_km: Option<(f64, f64)>,
) -> Option<Figure> {
    let sample: Vec<&Week> = weeks
        .iter()
        .filter(|w| w.variation.kind == VariationKind::Sample)
        .collect();
    if sample.len() < 2 {
        return None;
    }
    // Per mode: (km, soc %, speed km/h, cumulative MJ), regions joined end to end.
    let traces: Vec<(Mode, Vec<[f64; 4]>)> = sample
        .iter()
        .map(|w| {
            let mut out = Vec::new();
            let (mut s0, mut e0) = (0.0, 0.0);
            for r in &w.regions {
                for p in &r.trace {
                    out.push([
                        (s0 + p.s_m) / 1e3,
                        p.soc * 100.0,
                        p.v_mps * 3.6,
                        (e0 + p.energy_j) / 1e6,
                    ]);
                }
                s0 += r.distance_m;
                e0 += r.energy_j;
            }
            (w.mode, out)
        })
        .collect();
    let (lo, hi) = window_km.unwrap_or((0.0, f64::INFINITY));
    let inside = |p: &&[f64; 4]| p[0] >= lo && p[0] <= hi;
    let height = 820.0;
    let mut svg = open(height, title);
    let labels = ["SoC [%]", "speed [km/h]", "energy used [MJ]"];
    let x = Ticks::of(
        traces
            .iter()
            .flat_map(|t| t.1.iter().filter(inside).map(|p| p[0])),
    );
    let panel_h = 200.0;
    for (k, label) in labels.iter().enumerate() {
        let y = Ticks::of(
            traces
                .iter()
                .flat_map(|t| t.1.iter().filter(inside).map(|p| p[k + 1])),
        );
        let panel = Panel {
            y0: TOP + k as f64 * (panel_h + 40.0),
            h: panel_h,
            x,
            y,
        };
        panel.axes(
            &mut svg,
            label,
            if k == 2 { "distance [km]" } else { "" },
            true,
        );
        for (mode, t) in &traces {
            // At most about 4,000 points a line: every n-th stage.
            let pts: Vec<&[f64; 4]> = t.iter().filter(inside).collect();
            let every = (pts.len() / 4000).max(1);
            let line: Vec<String> = pts
                .iter()
                .step_by(every)
                .map(|p| format!("{:.1},{:.1}", panel.px(p[0]), panel.py(p[k + 1])))
                .collect();
            let _ = writeln!(
                svg,
                r##"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.2"/>"##,
                line.join(" "),
                colour(*mode)
            );
        }
        if k == 0 {
            // Route labels and charges along the top panel.
            let mut s = 0.0;
            let charges = &sample[0].variation.charges;
            for r in 0..sample[0].variation.n_routes {
                let len = campaign.week.routes[r].route.length_m / 1e3;
                let mid = s + len / 2.0;
                if mid >= lo && mid <= hi {
                    let _ = writeln!(
                        svg,
                        r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="9" fill="{GREY}">{}</text>"##,
                        panel.px(mid),
                        panel.y0 + 12.0,
                        escape(&campaign.week.routes[r].label)
                    );
                }
                s += len;
                if charges.contains(&r) && s >= lo && s <= hi {
                    let _ = writeln!(
                        svg,
                        r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="green" stroke-dasharray="4 3"/>"##,
                        panel.px(s),
                        panel.y0,
                        panel.px(s),
                        panel.y0 + panel.h
                    );
                }
            }
        }
    }
    let items: Vec<(&str, &str)> = traces
        .iter()
        .map(|(m, _)| (mode_name(*m), colour(*m)))
        .collect();
    // In the energy panel's top left corner, where both lines start low.
    legend(
        &mut svg,
        &items,
        LEFT + 16.0,
        TOP + 2.0 * (panel_h + 40.0) + 22.0,
    );
    svg.push_str("</svg>\n");
    Some(Figure {
        name: name.into(),
        svg,
    })
}

/// Every figure of the campaign.
pub fn all(
    campaign: &Campaign,
    weeks: &[Week],
    metrics: &[WeekMetrics],
    savings: &[f64],
    gain: &[f64],
) -> Vec<Figure> {
    let study: Vec<usize> = (0..weeks.len())
        .filter(|&i| weeks[i].variation.kind != VariationKind::Sample)
        .collect();
    let realistic_max = study
        .iter()
        .filter(|&&i| weeks[i].variation.kind == VariationKind::Realistic)
        .map(|&i| weeks[i].variation.frequency)
        .max();
    let groups = |mode: Option<Mode>, extended: bool, value: &dyn Fn(usize) -> f64| {
        let mut g: Vec<(usize, Vec<f64>)> = Vec::new();
        for &i in &study {
            let v = weeks[i].variation;
            if mode.is_some_and(|m| m != weeks[i].mode) {
                continue;
            }
            if !extended && v.kind != VariationKind::Realistic {
                continue;
            }
            let x = value(i);
            match g.iter_mut().find(|e| e.0 == v.frequency) {
                Some(e) => e.1.push(x),
                None => g.push((v.frequency, vec![x])),
            }
        }
        g.sort_by_key(|e| e.0);
        g
    };
    let modes = campaign.modes();
    let both = |extended: bool, value: &dyn Fn(usize) -> f64| -> Vec<BoxSeries> {
        modes
            .iter()
            .map(|&m| BoxSeries {
                name: mode_name(m),
                colour: colour(m),
                groups: groups(Some(m), extended, value),
            })
            .collect()
    };
    let mut out = Vec::new();
    let one_mode = modes.first().copied();
    let mpg = |i: usize| metrics[i].mpg.unwrap_or(f64::NAN);
    let mpge = |i: usize| metrics[i].mpge.unwrap_or(f64::NAN);
    let tag = realistic_max.map_or(String::new(), |m| {
        format!(" (1-{m} charges, Algorithm 4.1)")
    });
    if realistic_max.is_some() {
        out.push(box_plot(
            "fig5_1_energy",
            &format!("Weekly energy consumption{tag}"),
            "energy [MJ]",
            &both(false, &|i| metrics[i].energy_mj),
        ));
        out.push(box_plot(
            "fig5_2_savings",
            &format!("Weekly energy savings, route by route less grouped{tag}"),
            "savings [MJ]",
            &[BoxSeries {
                name: "savings",
                colour: GREY,
                groups: groups(one_mode, false, &|i| savings[i]),
            }],
        ));
        out.push(box_plot(
            "fig5_3_battery",
            &format!("Weekly battery energy{tag}"),
            "battery energy [kWh]",
            &both(false, &|i| metrics[i].battery_kwh),
        ));
        out.push(box_plot(
            "fig5_4_fuel",
            &format!("Weekly fuel consumption{tag}"),
            "fuel [g]",
            &both(false, &|i| metrics[i].fuel_g),
        ));
        out.push(box_plot(
            "fig5_5_mpg",
            &format!("MPG of the week variations (Eq. 5.1){tag}"),
            "MPG",
            &both(false, &mpg),
        ));
        out.push(box_plot(
            "fig5_6_mpge",
            &format!("MPGe of the week variations (Eq. 5.2){tag}"),
            "MPGe",
            &both(false, &mpge),
        ));
    }
    out.push(box_plot(
        "fig5_7_extended_energy",
        "Weekly energy consumption, all frequencies",
        "energy [MJ]",
        &both(true, &|i| metrics[i].energy_mj),
    ));
    out.push(box_plot(
        "fig5_8_extended_savings",
        "Weekly energy savings, all frequencies",
        "savings [MJ]",
        &[BoxSeries {
            name: "savings",
            colour: GREY,
            groups: groups(one_mode, true, &|i| savings[i]),
        }],
    ));
    out.push(box_plot(
        "fig5_9_extended_mpge",
        "Weekly MPGe, all frequencies",
        "MPGe",
        &both(true, &mpge),
    ));
    out.push(band(
        "fig5_10_mpge_gain",
        "MPGe gain of grouped over route by route (Eq. 5.3)",
        "MPGe gain [%]",
        &groups(one_mode, true, &|i| gain[i]),
    ));
    let region_points = |mode: Mode, f: &dyn Fn(&super::RegionResult) -> f64| -> Vec<(f64, f64)> {
        study
            .iter()
            .filter(|&&i| weeks[i].mode == mode)
            .flat_map(|&i| weeks[i].regions.iter().map(|r| (r.distance_m / 1e3, f(r))))
            .collect()
    };
    let region_mpge = |r: &super::RegionResult| {
        super::metrics::mpge(r.distance_m, r.fuel_g, r.battery_kwh).unwrap_or(f64::NAN)
    };
    out.push(scatter(
        "fig5_11_region_mpge",
        "MPGe of each region against the distance between charges",
        "distance between charges [km]",
        "MPGe",
        &modes
            .iter()
            .map(|&m| Scatter {
                name: mode_name(m),
                colour: colour(m),
                points: region_points(m, &region_mpge),
            })
            .collect::<Vec<_>>(),
    ));
    if modes.contains(&Mode::RouteByRoute) {
        let rbr = Some(Mode::RouteByRoute);
        out.push(box_plot(
            "fig5_12_utility_factor",
            "Utility factor, route by route",
            "utility factor",
            &[BoxSeries {
                name: "route by route",
                colour: BLUE,
                groups: groups(rbr, true, &|i| metrics[i].utility_factor),
            }],
        ));
        out.push(scatter(
            "fig5_13_uf_distance",
            "Utility factor of each region against the distance between charges, route by route",
            "distance between charges [km]",
            "utility factor",
            &[Scatter {
                name: "route by route",
                colour: BLUE,
                points: region_points(Mode::RouteByRoute, &|r| r.cd_distance_m / r.distance_m),
            }],
        ));
        let b3: Vec<(f64, f64)> = study
            .iter()
            .filter(|&&i| weeks[i].mode == Mode::RouteByRoute)
            .map(|&i| (metrics[i].std_region_km, metrics[i].utility_factor))
            .collect();
        out.push(scatter(
            "figB_3_uf_allocation",
            "Weekly utility factor against the spread of distances between charges, route by route",
            "standard deviation of distance between charges [km]",
            "utility factor",
            &[Scatter {
                name: "route by route",
                colour: BLUE,
                points: b3,
            }],
        ));
    }
    out.push(box_plot(
        "figB_1_extended_battery",
        "Weekly battery energy, all frequencies",
        "battery energy [kWh]",
        &both(true, &|i| metrics[i].battery_kwh),
    ));
    out.push(box_plot(
        "figB_2_extended_fuel",
        "Weekly fuel consumption, all frequencies",
        "fuel [g]",
        &both(true, &|i| metrics[i].fuel_g),
    ));
    if let Some(f) = sample_traces(
        campaign,
        weeks,
        "fig4_4_sample",
        "Sample (Table 4.3): SoC, speed and energy along three days",
        None,
    ) {
        out.push(f);
    }
    let length_km = weeks
        .iter()
        .find(|w| w.variation.kind == VariationKind::Sample)
        .map_or(0.0, |w| {
            w.regions.iter().map(|r| r.distance_m).sum::<f64>() / 1e3
        });
    let window = if length_km >= 80.0 {
        (60.0, 80.0)
    } else {
        (length_km * 0.4, length_km * 0.55)
    };
    if let Some(f) = sample_traces(
        campaign,
        weeks,
        "fig4_5_sample_zoom",
        &format!("Sample, {:.0}-{:.0} km enlarged", window.0, window.1),
        Some(window),
    ) {
        out.push(f);
    }
    out
}
