//! One-dimensional minimisation shared by the simulator (the least-power torque of a machine)
//! and the DP's forward pass (engine power between grid points).
//!
//! Guarantee: [`golden_section`] evaluates exactly two points to start and one per iteration, in
//! a fixed order, so callers that track the best evaluation see the same sequence every run.

/// 1/φ, the golden section's shrink factor.
const INV_PHI: f64 = 0.618_033_988_749_894_9;

/// The last bracket of a golden-section search: its ends and its two interior points, each with
/// its evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bracket<T> {
    pub a: f64,
    pub b: f64,
    pub c: (f64, T),
    pub d: (f64, T),
}

/// Golden-section search for the least `cost` of `eval` over [a, b] (unimodal there): the
/// bracket shrinks `iterations` times; `seen` gets every evaluation in the order it is made.
pub fn golden_section<T>(
    mut a: f64,
    mut b: f64,
    iterations: usize,
    mut eval: impl FnMut(f64) -> T,
    cost: impl Fn(&T) -> f64,
    mut seen: impl FnMut(&T),
) -> Bracket<T> {
    let mut c = b - INV_PHI * (b - a);
    let mut d = a + INV_PHI * (b - a);
    let mut fc = eval(c);
    seen(&fc);
    let mut fd = eval(d);
    seen(&fd);
    for _ in 0..iterations {
        if cost(&fc) <= cost(&fd) {
            b = d;
            d = c;
            fd = fc;
            c = b - INV_PHI * (b - a);
            fc = eval(c);
            seen(&fc);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + INV_PHI * (b - a);
            fd = eval(d);
            seen(&fd);
        }
    }
    Bracket {
        a,
        b,
        c: (c, fc),
        d: (d, fd),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_a_parabola_minimum_and_reports_every_evaluation() {
        let mut n = 0;
        let g = golden_section(
            -3.0,
            5.0,
            60,
            |x| (x - 1.25) * (x - 1.25),
            |y| *y,
            |_| n += 1,
        );
        assert_eq!(n, 62);
        assert!(
            (g.c.0 - 1.25).abs() < 1e-9 && (g.d.0 - 1.25).abs() < 1e-9,
            "{g:?}"
        );
        assert!(g.a <= g.c.0 && g.c.0 <= g.d.0 && g.d.0 <= g.b, "{g:?}");
    }
}
