//! The diagnosis as text and as SVG figures: signals before and after with the located windows
//! shaded, the Eq. (2.24) error distributions, cumulative fuel (in the manner of Figs. 2.16-2.37).
//!
//! Guarantee: output depends only on the [`Diagnosis`]; text escapes nothing it does not print.

use std::fmt::Write as _;

use super::model::OpenLoop;
use super::recording::Recording;
use super::Diagnosis;

fn fmt_param(p: &crate::protocol::diagnosis::Parameter) -> String {
    let refit = p.held_out_value.map_or(String::new(), |v| {
        format!("; refitted on held-out data: {v:.5}")
    });
    // Dimensionless parameters carry the unit "1", which reads badly after a number.
    let unit = if p.unit == "1" {
        String::new()
    } else {
        format!(" {}", p.unit)
    };
    match (p.ci_low, p.ci_high) {
        (Some(a), Some(b)) => format!(
            "{} = {:.5}{unit} (interval {:.5} … {:.5}: the 95 % noise interval ±{:.5}, widened to take in the same term refitted on held-out data{refit})",
            p.name, p.value, a, b, p.noise_half_width
        ),
        _ => format!("{} = {:.5}{unit} (not identified alone)", p.name, p.value),
    }
}

/// The human-readable report.
pub fn text(d: &Diagnosis) -> String {
    let r = &d.report;
    let mut s = String::new();
    let _ = writeln!(s, "vehicle: {}", r.vehicle);
    let _ = writeln!(s, "calibration: {}", r.calibrate.join(", "));
    let _ = writeln!(s, "held out: {} ({})", r.validate.join(", "), r.held_out);
    let _ = writeln!(s, "verdict: {} ({})", r.verdict, r.verdict_reason);
    if !r.sensors.is_empty() {
        let _ = writeln!(
            s,
            "\nsensor models (fitted before any term, against the model without terms; nuisance, not physics):"
        );
        for m in &r.sensors {
            let mut parts = vec![format!(
                "delay {:+.2} s{}",
                m.delay_s,
                if m.drift_ppm != 0.0 {
                    format!(" drifting {:+.0} ppm", m.drift_ppm)
                } else {
                    String::new()
                }
            )];
            if m.lag_s > 0.0 {
                parts.push(format!("lag {:.2} s", m.lag_s));
            }
            if m.hold_ticks > 1 {
                parts.push(format!("updates every {} ticks", m.hold_ticks));
            }
            if m.lost_frames > 0 {
                parts.push(format!("{} samples left out", m.lost_frames));
            }
            if m.partial_ticks > 0 {
                parts.push(format!(
                    "{} ticks the engine started or stopped in",
                    m.partial_ticks
                ));
            }
            let _ = writeln!(
                s,
                "  {} on {}: {} (residual cut {:.0} %)",
                m.channel,
                m.recording,
                parts.join(", "),
                m.residual_cut * 100.0
            );
        }
    }
    let _ = writeln!(s, "\nlocated: {}", r.located.component);
    if !r.located.trace.is_empty() {
        let _ = writeln!(s, "  trace: {}", r.located.trace.join(" → "));
    }
    for e in &r.located.evidence {
        let _ = writeln!(s, "  - {e}");
    }
    for m in &r.mismatches {
        let w: Vec<String> = m
            .windows
            .iter()
            .take(6)
            .map(|w| format!("{:.0}-{:.0} s", w[0], w[1]))
            .collect();
        let more = if m.windows.len() > 6 {
            format!(" (+{} more)", m.windows.len() - 6)
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "mismatch in {} on {}: {}{}; {}",
            m.signal,
            m.recording,
            w.join(", "),
            more,
            if m.conditions.is_empty() {
                "no single operating condition selects it".to_owned()
            } else {
                m.conditions.join(", ")
            }
        );
    }
    for (i, e) in r.effects.iter().enumerate() {
        let _ = writeln!(s, "\neffect: {} — {}", e.name, e.description);
        if let Some(c) = super::library::candidate(&e.name) {
            let _ = writeln!(s, "  driven by: {}", c.driven_by);
        }
        for p in &e.parameters {
            let _ = writeln!(s, "  {}", fmt_param(p));
        }
        for c in &e.combinations {
            let terms: Vec<String> = c
                .coefficients
                .iter()
                .map(|(k, v)| format!("{v:.4}·{k}"))
                .collect();
            let _ = writeln!(
                s,
                "  identified combination: {} = {:.5} ± {:.5}",
                terms.join(" + "),
                c.value,
                c.half_width
            );
        }
        // The second term of a pair is tested against the model with the first, at the
        // stricter pair level.
        let test = if i == 0 {
            "held-out test against the model"
        } else {
            "held-out pair test against the model with the term above"
        };
        let _ = writeln!(
            s,
            "  {test}: likelihood ratio {:.1} (threshold {:.1}), best channel gain {:.0} %",
            e.held_out_lr,
            e.held_out_threshold,
            e.held_out_gain * 100.0
        );
        let channels: std::collections::BTreeSet<&String> = e
            .rmse_calibration
            .keys()
            .chain(e.rmse_validation.keys())
            .collect();
        let pair = |v: Option<&[f64; 2]>| {
            v.map_or("unchanged".to_owned(), |v| {
                format!("{:.4} → {:.4}", v[0], v[1])
            })
        };
        for k in channels {
            let _ = writeln!(
                s,
                "  RMSE {k}: calibration {}, held out {}",
                pair(e.rmse_calibration.get(k)),
                pair(e.rmse_validation.get(k))
            );
        }
        for (k, v) in &e.cumulative_validation {
            let _ = writeln!(
                s,
                "  held-out totals over {:.0} s windows ({k}), RMS: {:.2} → {:.2}",
                super::fit::CUMULATIVE_WINDOW_S,
                v[0],
                v[1]
            );
        }
        for k in &e.regime_checks {
            let sides = |b: [bool; 2]| match b {
                [true, true] => "both sides",
                [true, false] => "the first side",
                [false, true] => "the second side",
                _ => "neither side",
            };
            let _ = writeln!(
                s,
                "  regime test {}: acts on {}, held-out cut per side {:.0} % / {:.0} %{}",
                k.split,
                sides(k.acts_in),
                k.side_cut[0] * 100.0,
                k.side_cut[1] * 100.0,
                if k.split_threshold > 0.0 {
                    format!(
                        ", refitted per side it keeps {:.0} % / {:.0} % of its effect (split likelihood ratio {:.1}, threshold {:.1})",
                        k.agreement[0] * 100.0,
                        k.agreement[1] * 100.0,
                        k.split_lr,
                        k.split_threshold
                    )
                } else {
                    String::new()
                }
            );
        }
    }
    if r.effects.is_empty() {
        let _ = writeln!(s, "\nno library term passes the held-out test");
    }
    for h in r.residual_hints.iter().filter(|h| h.significant) {
        let t: Vec<String> = h
            .terms
            .iter()
            .map(|(k, v)| format!("{v:+.4e}·{k}"))
            .collect();
        let _ = writeln!(
            s,
            "residual hint ({}): {} (held-out LR {:.1} > {:.1})",
            h.signal,
            t.join(" "),
            h.held_out_lr,
            h.held_out_threshold
        );
    }
    let _ = writeln!(s, "\nTable 2.4 layout (model: open loop, before → after the accepted terms; errors: mean |Eq. 2.24| %)");
    // Recording names are printed whole: the column is as wide as the longest.
    let wn = r
        .table
        .iter()
        .map(|t| t.recording.chars().count())
        .max()
        .unwrap_or(9)
        .max(9);
    let _ = writeln!(s, "{:<wn$} {:>5} {:>8} {:>7} {:>9} {:>8} {:>8} {:>24} {:>17} {:>17} | {:>11} {:>11} {:>11} {:>11}",
        "recording", "role", "dist m", "time s", "fuel g", "batt kWh", "tot MJ", "model fuel g (vs data)", "model kWh", "model MJ", "SoC err %", "I err %", "V err %", "fuel err %");
    for t in &r.table {
        let pct = |m: f64, d: f64| {
            if d.abs() > 1e-9 {
                format!("({:+.1}%)", (m - d) / d.abs() * 100.0)
            } else {
                String::new()
            }
        };
        let _ = writeln!(
            s,
            "{:<wn$} {:>5} {:>8.0} {:>7.0} {:>9.1} {:>8.3} {:>8.2} {:>7.1}→{:>7.1} {:>8} {:>6.3}→{:>6.3} {:>6.2}→{:>6.2} | {:>5.2}→{:>5.2} {:>5.1}→{:>5.1} {:>5.2}→{:>5.2} {:>5.1}→{:>5.1}",
            t.recording,
            &t.role[..3],
            t.distance_m,
            t.travel_time_s,
            t.fuel_g,
            t.battery_kwh,
            t.total_mj,
            t.model_before[0],
            t.model_after[0],
            pct(t.model_after[0], t.fuel_g),
            t.model_before[1],
            t.model_after[1],
            t.model_before[2],
            t.model_after[2],
            t.error_before[0],
            t.error_after[0],
            t.error_before[1],
            t.error_after[1],
            t.error_before[2],
            t.error_after[2],
            t.error_before[3],
            t.error_after[3],
        );
    }
    let _ = writeln!(
        s,
        "\ncandidates (each fitted alone on calibration, tested on held-out data):"
    );
    for c in &r.candidates {
        let ps: Vec<String> = c
            .parameters
            .iter()
            .take(3)
            .map(|p| format!("{}={:.4}", p.name, p.value))
            .collect();
        let _ = writeln!(
            s,
            "  {:<24} {:<44} cal gain {:>5.1} %  held-out LR {:>10.1} (thr {:>5.1})  {}{}",
            c.name,
            ps.join(" "),
            c.calibration_gain * 100.0,
            c.held_out_lr,
            c.held_out_threshold,
            if c.accepted { "NAMED; " } else { "" },
            c.note
        );
    }
    let _ = writeln!(s, "\nelapsed: {:.2} s", r.elapsed_s);
    s
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A line panel: series (values, colour, label) over time, windows shaded.
fn panel(
    s: &mut String,
    y0: f64,
    title: &str,
    time: &[f64],
    series: &[(&[f64], &str, &str)],
    windows: &[[f64; 2]],
) {
    let (x0, w, h) = (60.0, 820.0, 170.0);
    let t_max = time.last().copied().unwrap_or(1.0).max(1e-9);
    let ticks = crate::svg::Ticks::of(series.iter().flat_map(|(v, _, _)| v.iter().copied()));
    let (lo, hi) = (ticks.lo, ticks.hi);
    let px = |t: f64| x0 + t / t_max * w;
    let py = |v: f64| y0 + h - (v - lo) / (hi - lo) * h;
    let _ = writeln!(
        s,
        r##"<text x="{x0}" y="{}" font-size="13">{}</text>"##,
        y0 - 6.0,
        esc(title)
    );
    for win in windows {
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{y0}" width="{:.1}" height="{h}" fill="#f5c542" fill-opacity="0.3"/>"##,
            px(win[0]),
            (px(win[1]) - px(win[0])).max(0.5)
        );
    }
    let _ = writeln!(
        s,
        r##"<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="#888"/>"##
    );
    for v in ticks.values() {
        let y = py(v);
        let _ = writeln!(
            s,
            r##"<line x1="{x0}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.0}" y="{:.1}" font-size="10" text-anchor="end">{}</text>"##,
            x0 + w,
            x0 - 4.0,
            y + 3.5,
            ticks.label(v)
        );
    }
    let t_ticks = crate::svg::Ticks::new(0.0, t_max);
    for t in t_ticks.values().into_iter().filter(|t| *t <= t_max + 1e-9) {
        let _ = writeln!(
            s,
            r##"<text x="{:.1}" y="{:.0}" font-size="9" fill="#666" text-anchor="middle">{} s</text>"##,
            px(t),
            y0 + h + 11.0,
            t_ticks.label(t)
        );
    }
    for (i, (v, colour, label)) in series.iter().enumerate() {
        let step = (v.len() / 1500).max(1);
        let pts: Vec<String> = v
            .iter()
            .zip(time)
            .step_by(step)
            .map(|(x, t)| format!("{:.1},{:.1}", px(*t), py(*x)))
            .collect();
        let _ = writeln!(
            s,
            r##"<polyline fill="none" stroke="{colour}" stroke-width="1" points="{}"/>"##,
            pts.join(" ")
        );
        let _ = writeln!(
            s,
            r##"<text x="{:.0}" y="{:.0}" font-size="11" fill="{colour}">{}</text>"##,
            x0 + w - 240.0 + 80.0 * i as f64,
            y0 - 6.0,
            esc(label)
        );
    }
}

fn histogram(s: &mut String, y0: f64, title: &str, before: &[u32], after: &[u32]) {
    let (x0, w, h) = (60.0, 820.0, 120.0);
    let _ = writeln!(
        s,
        r##"<text x="{x0}" y="{}" font-size="13">{}</text>"##,
        y0 - 6.0,
        esc(title)
    );
    let top = before
        .iter()
        .chain(after)
        .copied()
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let bw = w / before.len() as f64;
    for (i, (b, a)) in before.iter().zip(after).enumerate() {
        let x = x0 + i as f64 * bw;
        let hb = *b as f64 / top * h;
        let ha = *a as f64 / top * h;
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#c0392b" fill-opacity="0.6"/>"##,
            x + 2.0,
            y0 + h - hb,
            bw / 2.0 - 3.0,
            hb
        );
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#2471a3" fill-opacity="0.8"/>"##,
            x + bw / 2.0,
            y0 + h - ha,
            bw / 2.0 - 3.0,
            ha
        );
        // The end bins also hold every error beyond them.
        let label = match i {
            0 => "below −40 %".to_owned(),
            9 => "above 40 %".to_owned(),
            _ => format!("{}…{} %", -50 + 10 * i as i32, -40 + 10 * i as i32),
        };
        let _ = writeln!(
            s,
            r##"<text x="{:.1}" y="{:.1}" font-size="9">{label}</text>"##,
            x + 4.0,
            y0 + h + 11.0,
        );
    }
    let _ = writeln!(
        s,
        r##"<text x="{:.0}" y="{:.0}" font-size="11" fill="#c0392b">before</text><text x="{:.0}" y="{:.0}" font-size="11" fill="#2471a3">after</text>"##,
        x0 + w - 120.0,
        y0 - 6.0,
        x0 + w - 60.0,
        y0 - 6.0
    );
}

fn cumulative(v: &[f64], dt: f64) -> Vec<f64> {
    let mut acc = 0.0;
    v.iter()
        .map(|x| {
            acc += x * dt;
            acc
        })
        .collect()
}

/// One SVG per recording: SoC, current, voltage and fuel rate (data, model before, after) with
/// the mismatch windows shaded, the Eq. (2.24) error distributions of current and fuel, and the
/// cumulative fuel.
pub fn figures(d: &Diagnosis) -> Vec<(String, String)> {
    let recs: Vec<&Recording> = d.cal.iter().chain(&d.val).collect();
    let mut out = Vec::new();
    for (i, r) in recs.iter().enumerate() {
        let (b, a): (&OpenLoop, &OpenLoop) = (&d.open_before[i], &d.open_after[i]);
        let windows: Vec<[f64; 2]> = d
            .report
            .mismatches
            .iter()
            .filter(|m| m.recording == r.name)
            .flat_map(|m| m.windows.clone())
            .collect();
        let mut s = String::new();
        let _ = writeln!(
            s,
            r##"<svg xmlns="http://www.w3.org/2000/svg" width="900" height="1560" font-family="sans-serif">"##
        );
        let _ = writeln!(s, r##"<rect width="900" height="1560" fill="white"/>"##);
        let _ = writeln!(
            s,
            r##"<text x="10" y="18" font-size="14">{} — verdict {}; located: {}</text>"##,
            esc(&r.name),
            d.report.verdict,
            esc(&d.report.located.component)
        );
        let soc_pct = |v: &[f64]| v.iter().map(|x| x * 100.0).collect::<Vec<f64>>();
        let (sd, sb, sa) = (soc_pct(&r.soc), soc_pct(&b.soc), soc_pct(&a.soc));
        let t = &r.time_s;
        let lines = |x: &'static str, y: &'static str, z: &'static str| {
            [(x, "#222"), (y, "#c0392b"), (z, "#2471a3")]
        };
        let l = lines("data", "model before", "model after");
        panel(
            &mut s,
            50.0,
            "SoC, % (open loop)",
            t,
            &[
                (&sd, l[0].1, l[0].0),
                (&sb, l[1].1, l[1].0),
                (&sa, l[2].1, l[2].0),
            ],
            &windows,
        );
        panel(
            &mut s,
            260.0,
            "battery current, A (open loop)",
            t,
            &[
                (&r.current_a, l[0].1, l[0].0),
                (&b.current_a, l[1].1, l[1].0),
                (&a.current_a, l[2].1, l[2].0),
            ],
            &windows,
        );
        panel(
            &mut s,
            470.0,
            "battery voltage, V (open loop)",
            t,
            &[
                (&r.voltage_v, l[0].1, l[0].0),
                (&b.voltage_v, l[1].1, l[1].0),
                (&a.voltage_v, l[2].1, l[2].0),
            ],
            &windows,
        );
        panel(
            &mut s,
            680.0,
            "fuel rate, g/s (open loop)",
            t,
            &[
                (&r.fuel_gps, l[0].1, l[0].0),
                (&b.fuel_gps, l[1].1, l[1].0),
                (&a.fuel_gps, l[2].1, l[2].0),
            ],
            &windows,
        );
        let (cd, cb, ca) = (
            cumulative(&r.fuel_gps, r.dt_s),
            cumulative(&b.fuel_gps, r.dt_s),
            cumulative(&a.fuel_gps, r.dt_s),
        );
        panel(
            &mut s,
            890.0,
            "cumulative fuel, g (Eq. 2.34)",
            t,
            &[
                (&cd, l[0].1, l[0].0),
                (&cb, l[1].1, l[1].0),
                (&ca, l[2].1, l[2].0),
            ],
            &windows,
        );
        let m = |data: &[f64], model: &[f64]| super::compare::metrics(data, model).error_histogram;
        histogram(
            &mut s,
            1100.0,
            "current error distribution, Eq. (2.24)",
            &m(&r.current_a, &b.current_a),
            &m(&r.current_a, &a.current_a),
        );
        histogram(
            &mut s,
            1290.0,
            "fuel error distribution, Eq. (2.24)",
            &m(&r.fuel_gps, &b.fuel_gps),
            &m(&r.fuel_gps, &a.fuel_gps),
        );
        let _ = writeln!(s, "</svg>");
        let stem: String = r
            .name
            .trim_end_matches(".csv")
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        out.push((format!("{stem}.svg"), s));
    }
    out
}

/// The component residuals of the model without terms, with physical features, as CSV: one row
/// per sample of every calibration and held-out recording (`role` is `cal` or `val`). Comparison
/// tools read it (`phevlab scenarios --score` writes it per case, scripts/pysindy_compare.py reads
/// it; `phevlab.diagnose` returns it as a DataFrame).
pub fn residuals_csv(d: &Diagnosis) -> String {
    let mut s = String::from(
        "role,t_s,v_mps,a_mps2,soc,i_a,v_batt_v,p_batt_w,temp_c,engine_on,fuel_model_gps,r_current,r_voltage,r_soc,r_fuel,r_speed\n",
    );
    let recs: Vec<(&str, &Recording)> = d
        .cal
        .iter()
        .map(|r| ("cal", r))
        .chain(d.val.iter().map(|r| ("val", r)))
        .collect();
    for (i, (role, r)) in recs.iter().enumerate() {
        let ch = &d.comp_before[i];
        for k in 0..r.len() {
            let a = if k + 1 < r.len() {
                (r.speed_mps[k + 1] - r.speed_mps[k]) / r.dt_s
            } else {
                0.0
            };
            let res: Vec<f64> = super::model::Channel::ALL
                .iter()
                .map(|&c| super::model::recorded(r, c)[k] - ch.get(c)[k])
                .collect();
            let _ = writeln!(
                s,
                "{role},{},{},{a},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.time_s[k],
                r.speed_mps[k],
                r.soc[k],
                r.current_a[k],
                r.voltage_v[k],
                r.current_a[k] * r.voltage_v[k],
                r.temp_c.as_ref().map_or(25.0, |t| t[k]),
                u8::from(r.engine_radps[k] > 0.0),
                ch.fuel_gps[k],
                res[0],
                res[1],
                res[2],
                res[3],
                res[4]
            );
        }
    }
    s
}
