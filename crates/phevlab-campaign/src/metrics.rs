//! The study's metrics (§5.1): total energy (Eq. 2.37), MPG (Eq. 5.1), MPGe (Eq. 5.2, 33.7 kWh a
//! gallon), MPGe gain (Eq. 5.3), the utility factor, the distance between charges, and the
//! order statistics of `summary.json`.
//!
//! Utility factor (share of distance driven on electricity): the thesis computes it route by route
//! only, by separating the charge-depleting distance from the charge-sustaining rest. Route by
//! route, UF = Σ over regions of the charge-depleting distance / the distance, where a region's
//! charge-depleting distance is the distance driven from its charge until SoC first falls to
//! SoC_T + 0.5 percentage points (all of it if it never does): the thesis's all-electric-then-
//! sustaining split. Grouped, a blended plan reaches SoC_T only near the region's end, so the same
//! ratio would be near 1 by construction and not the electric share; the grouped UF is left blank
//! (NaN) in every output. Compare modes by MPGe.

use crate::protocol::campaign::Stats;
use crate::units::{G_PER_GALLON_GASOLINE, M_PER_MILE};

/// Eq. (5.2)'s EPA equivalence, as the thesis writes it: 33.7 kWh ↔ 1 gallon.
pub const KWH_PER_GALLON: f64 = 33.7;

/// Eq. (5.1): miles per gallon; None without fuel.
pub fn mpg(distance_m: f64, fuel_g: f64) -> Option<f64> {
    let gallons = fuel_g / G_PER_GALLON_GASOLINE;
    (gallons > 0.0).then(|| distance_m / M_PER_MILE / gallons)
}

/// Eq. (5.2): miles per gallon equivalent; None when no net energy is used.
pub fn mpge(distance_m: f64, fuel_g: f64, battery_kwh: f64) -> Option<f64> {
    let gallons = fuel_g / G_PER_GALLON_GASOLINE + battery_kwh / KWH_PER_GALLON;
    (gallons > 0.0).then(|| distance_m / M_PER_MILE / gallons)
}

/// Eq. (5.3), %.
pub fn mpge_gain_percent(mpge_grouped: f64, mpge_route_by_route: f64) -> f64 {
    (mpge_grouped - mpge_route_by_route) / mpge_grouped * 100.0
}

/// Order statistics of the finite values (linear interpolation between order statistics, as
/// numpy's default and R's type 7); None when there are none.
pub fn quantiles(values: &[f64]) -> Option<Stats> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let h = (v.len() - 1) as f64 * p;
        let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
        v[lo] + (h - lo as f64) * (v[hi] - v[lo])
    };
    Some(Stats {
        count: v.len(),
        min: v[0],
        q1: q(0.25),
        median: q(0.5),
        q3: q(0.75),
        max: v[v.len() - 1],
        mean: v.iter().sum::<f64>() / v.len() as f64,
    })
}

/// Mean and population standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}
