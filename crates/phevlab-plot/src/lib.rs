//! What every hand-written SVG figure needs: "nice" axis ticks and XML text escaping. The campaign
//! figures (`campaign::figures`) and the command line's figures (`phevlab` `plot`, `study/svg`)
//! share them, so every axis of every figure is labelled the same way.

/// Axis range and ticks: "nice" steps of 1, 2, 2.5 or 5 × 10^k, about five of them, covering
/// the data's range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ticks {
    pub lo: f64,
    pub hi: f64,
    pub step: f64,
}

impl Ticks {
    /// Ticks over [min, max]; a range of zero width is padded, a non-finite one becomes [0, 1].
    pub fn new(min: f64, max: f64) -> Ticks {
        let (mut min, mut max) = if min.is_finite() && max.is_finite() {
            (min, max)
        } else {
            (0.0, 1.0)
        };
        if max - min <= 1e-9 * max.abs().max(min.abs()).max(1e-12) {
            let pad = if min.abs() > 1e-9 {
                0.1 * min.abs()
            } else {
                1.0
            };
            min -= pad;
            max += pad;
        }
        let raw = (max - min) / 5.0;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 2.5, 5.0, 10.0]
            .iter()
            .map(|m| m * mag)
            .find(|s| *s >= raw)
            .unwrap_or(10.0 * mag);
        Ticks {
            lo: (min / step).floor() * step,
            hi: (max / step).ceil() * step,
            step,
        }
    }

    /// Ticks over the finite values of `values`.
    pub fn of(values: impl Iterator<Item = f64>) -> Ticks {
        let (lo, hi) = values
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        Ticks::new(lo, hi)
    }

    /// The tick positions, lo to hi.
    pub fn values(&self) -> Vec<f64> {
        let n = ((self.hi - self.lo) / self.step).round() as usize;
        (0..=n).map(|i| self.lo + self.step * i as f64).collect()
    }

    /// A tick's label with the fewest decimals that write every tick exactly (25 → 0, 2.5 → 1,
    /// 0.25 → 2), and no "-0".
    pub fn label(&self, v: f64) -> String {
        let digits = (0..6)
            .find(|d| {
                let scaled = self.step * 10f64.powi(*d);
                (scaled - scaled.round()).abs() < 1e-6 * scaled.max(1.0)
            })
            .unwrap_or(6) as usize;
        let v = if v.abs() < 1e-12 * self.step.max(1.0) {
            0.0
        } else {
            v
        };
        format!("{v:.digits$}")
    }

    /// 0 at lo, 1 at hi.
    pub fn frac(&self, v: f64) -> f64 {
        (v - self.lo) / (self.hi - self.lo)
    }
}

/// Text as SVG/XML character data or attribute value.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_steps_covering_the_range_with_exact_labels() {
        let t = Ticks::new(0.0, 8712.0);
        assert_eq!((t.lo, t.hi, t.step), (0.0, 10_000.0, 2000.0));
        assert_eq!(t.label(4000.0), "4000");
        let t = Ticks::new(0.26, 0.7);
        assert!((t.step - 0.1).abs() < 1e-12, "{t:?}");
        assert_eq!(t.label(0.3), "0.3");
        let t = Ticks::new(-1.0, 11.5);
        assert!((t.step - 2.5).abs() < 1e-12, "{t:?}");
        assert_eq!(t.label(-0.0), "0.0");
        assert!(Ticks::new(5.0, 5.0).values().len() >= 2);
        assert_eq!(Ticks::new(f64::NAN, 1.0), Ticks::new(0.0, 1.0));
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}

#[cfg(feature = "png")]
mod png;

/// The SVG rendered to PNG at its own size; an error in a build without the `png` feature.
pub fn png(svg: &str) -> Result<Vec<u8>, String> {
    #[cfg(feature = "png")]
    {
        png::render(svg)
    }
    #[cfg(not(feature = "png"))]
    {
        let _ = svg;
        Err("this build renders no PNG (phevlab-plot's `png` feature is off)".to_owned())
    }
}
