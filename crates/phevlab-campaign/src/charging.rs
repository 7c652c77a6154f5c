//! Charging variations: Algorithm 4.1 with Table 4.2's probabilities (realistic, 1-11 charges a
//! week) and the extended study's uniform placement among the route ends (§5.3).
//!
//! Guarantees: a variation is a function of (seed, kind, frequency, index) only — each draws from
//! its own ChaCha8 stream (`seed`, stream = kind·2^32 + frequency·2^16 + index), so adding
//! frequencies or variations never changes the others; it has exactly `frequency` charges at
//! distinct route ends, sorted.
//!
//! Choices where the thesis is silent or loose (documented in `campaigns/README.md` too):
//! - "Charging permutation": each day has two charge slots; the permutation is a uniformly
//!   random shuffle (Fisher-Yates) of the 2·days slots, and its first n_ch slots are the week's
//!   charges. A day's n_daily is the number of its slots among them (0, 1 or 2), so at most two
//!   charges a day, every n_ch-subset of slots equally likely.
//! - n_daily = 1: one location, drawn with Table 4.2's probabilities (home with p_home, else
//!   work on a weekday, public at the weekend). The algorithm's three independent Bernoulli
//!   lines would give 0 or 2 charges as often as 1; since each day type's probabilities sum to
//!   1, they are read as one categorical draw, which keeps n_ch exact.
//! - n_daily = 2: home and work (weekday) or home and public (weekend).
//! - A public charge goes to one of the day's distinct public places with equal probability; a
//!   charge happens after the day's last arrival at its place.
//! - Extended: n_ch distinct route ends out of all the week's route ends, uniformly (a partial
//!   Fisher-Yates shuffle); a charge after the last route changes nothing and is kept as drawn.
//! - The thesis draws n_ch uniformly in 1..=11; its study runs 50 variations at every n_ch
//!   (§5.2), which is what `variations_per_frequency` gives (stratified rather than drawn).

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{CampaignError, Week};
use crate::protocol::campaign::{ChargingFile, LocationKind, ProbabilitiesFile};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VariationKind {
    /// Algorithm 4.1.
    Realistic,
    /// Uniform among the route ends.
    Extended,
    /// Table 4.3's three-day sample.
    Sample,
}

/// One week's charging behaviour.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChargeVariation {
    pub kind: VariationKind,
    pub frequency: usize,
    /// 0-based within its frequency.
    pub index: usize,
    /// Route indices r after which a charge happens (sorted, distinct).
    pub charges: Vec<usize>,
    /// The routes driven are `0..n_routes` (the sample drives three days only).
    pub n_routes: usize,
}

impl ChargeVariation {
    /// The regions between charges: `(start, end)` route ranges from the week's start (a
    /// charge) to its end.
    pub fn regions(&self) -> Vec<(usize, usize)> {
        let mut bounds = vec![0];
        bounds.extend(
            self.charges
                .iter()
                .map(|c| c + 1)
                .filter(|&b| b < self.n_routes),
        );
        bounds.push(self.n_routes);
        bounds.windows(2).map(|w| (w[0], w[1])).collect()
    }
}

/// Uniform integers and probabilities from one ChaCha8 stream.
struct Draw(ChaCha8Rng);

impl Draw {
    fn new(seed: u64, kind: VariationKind, frequency: usize, index: usize) -> Draw {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let kind = match kind {
            VariationKind::Realistic => 1u64,
            VariationKind::Extended => 2,
            VariationKind::Sample => 3,
        };
        rng.set_stream((kind << 32) | ((frequency as u64) << 16) | index as u64);
        Draw(rng)
    }
    /// Uniform in 0..n (n ≥ 1), by rejection: no modulo bias.
    fn below(&mut self, n: usize) -> usize {
        let n = n as u64;
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let x = self.0.next_u64();
            if x < zone {
                return (x % n) as usize;
            }
        }
    }
    /// Uniform in [0, 1) with 53 random bits.
    fn unit(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// The first `k` of a uniformly shuffled `items` (partial Fisher-Yates).
    fn choose<T: Copy>(&mut self, items: &[T], k: usize) -> Vec<T> {
        let mut v = items.to_vec();
        for i in 0..k.min(v.len()) {
            let j = i + self.below(v.len() - i);
            v.swap(i, j);
        }
        v.truncate(k);
        // Only the k chosen are kept: a variation must not hold the capacity of every item.
        v.shrink_to_fit();
        v
    }
}

/// A day's possible charge points: the route after which each kind of charge happens.
#[derive(Debug, Clone, PartialEq)]
pub struct DayPoints {
    pub home: Option<usize>,
    pub work: Option<usize>,
    /// One per distinct public place, at its last arrival that day.
    pub public: Vec<usize>,
}

/// The charge points of each day (after the day's last arrival at each place).
pub fn day_points(week: &Week) -> Vec<DayPoints> {
    week.days
        .iter()
        .map(|day| {
            let routes = day.first..day.first + day.count;
            let last_at =
                |kind: LocationKind| routes.clone().rfind(|&r| week.routes[r].to_kind == kind);
            let mut places: Vec<&str> = Vec::new();
            for r in routes.clone() {
                let w = &week.routes[r];
                if w.to_kind == LocationKind::Public && !places.contains(&w.to.as_str()) {
                    places.push(&w.to);
                }
            }
            let public = places
                .iter()
                .filter_map(|p| routes.clone().rfind(|&r| week.routes[r].to == *p))
                .collect();
            DayPoints {
                home: last_at(LocationKind::Home),
                work: last_at(LocationKind::Work),
                public,
            }
        })
        .collect()
}

/// Algorithm 4.1 for one week with `n_ch` charges.
fn algorithm_4_1(
    draw: &mut Draw,
    week: &Week,
    points: &[DayPoints],
    p: &ProbabilitiesFile,
    n_ch: usize,
) -> Vec<usize> {
    // The charging permutation: two slots a day, shuffled; the first n_ch are charges.
    let slots: Vec<usize> = (0..week.days.len()).flat_map(|d| [d, d]).collect();
    let chosen = draw.choose(&slots, n_ch);
    let mut charges = Vec::with_capacity(n_ch);
    for (d, day) in week.days.iter().enumerate() {
        let n_daily = chosen.iter().filter(|&&s| s == d).count();
        let pts = &points[d];
        let public = |draw: &mut Draw| -> Option<usize> {
            match pts.public.len() {
                0 => None,
                n => Some(pts.public[draw.below(n)]),
            }
        };
        let (home, other) = match n_daily {
            0 => (false, None),
            1 => {
                let p_home = if day.weekend {
                    p.weekend_home
                } else {
                    p.weekday_home
                };
                // One categorical draw: home with p_home, else work / public.
                let u = draw.unit();
                if u < p_home {
                    (true, None)
                } else if day.weekend {
                    (false, public(draw))
                } else {
                    (false, pts.work)
                }
            }
            _ => (true, if day.weekend { public(draw) } else { pts.work }),
        };
        if home {
            charges.extend(pts.home);
        }
        charges.extend(other);
    }
    charges.sort_unstable();
    charges.dedup();
    charges
}

/// Every variation of a campaign's `charging` section, realistic first, by frequency and index.
pub fn variations(
    spec: &ChargingFile,
    week: &Week,
    file: &str,
) -> Result<Vec<ChargeVariation>, CampaignError> {
    let invalid = |field: &str, message: String| CampaignError::Invalid {
        file: file.to_owned(),
        field: field.to_owned(),
        message,
    };
    let n_routes = week.routes.len();
    let points = day_points(week);
    let mut out = Vec::new();
    if let Some(r) = &spec.realistic {
        let max = 2 * week.days.len();
        check_range(
            r.frequencies,
            max,
            "charging.realistic.frequencies",
            "two charges a day",
            &invalid,
        )?;
        if !(1..=10_000).contains(&r.variations_per_frequency) {
            return Err(invalid(
                "charging.realistic.variations_per_frequency",
                format!(
                    "{} is outside the allowed range [1, 10000]",
                    r.variations_per_frequency
                ),
            ));
        }
        let p = &r.probabilities;
        for (field, value) in [
            ("weekday_home", p.weekday_home),
            ("weekday_work", p.weekday_work),
            ("weekend_home", p.weekend_home),
            ("weekend_public", p.weekend_public),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(invalid(
                    &format!("charging.realistic.probabilities.{field}"),
                    format!("{value} is outside the allowed range [0, 1]"),
                ));
            }
        }
        for (field, sum) in [
            (
                "weekday_home + weekday_work",
                p.weekday_home + p.weekday_work,
            ),
            (
                "weekend_home + weekend_public",
                p.weekend_home + p.weekend_public,
            ),
        ] {
            if (sum - 1.0).abs() > 1e-9 {
                return Err(invalid(
                    &format!("charging.realistic.probabilities.{field}"),
                    format!("sums to {sum}; must be 1 (one charge a day picks one location)"),
                ));
            }
        }
        for (d, day) in week.days.iter().enumerate() {
            let pts = &points[d];
            let lacks = if pts.home.is_none() {
                Some("home")
            } else if !day.weekend && pts.work.is_none() && p.weekday_work > 0.0 {
                Some("work")
            } else if day.weekend && pts.public.is_empty() && p.weekend_public > 0.0 {
                Some("a public place")
            } else {
                None
            };
            if let Some(what) = lacks {
                return Err(invalid(
                    "week",
                    format!(
                        "{} never arrives at {what}, which Algorithm 4.1 may charge at",
                        day.name
                    ),
                ));
            }
        }
        let drawn: u64 = (r.frequencies[0]..=r.frequencies[1])
            .map(|n_ch| n_ch as u64 * r.variations_per_frequency as u64)
            .sum();
        if drawn > super::MAX_CHARGES_DRAWN {
            return Err(super::budget::too_many(
                file,
                "charging.realistic.variations_per_frequency",
                drawn,
                super::MAX_CHARGES_DRAWN,
                "charges drawn over the variations",
            ));
        }
        for n_ch in r.frequencies[0]..=r.frequencies[1] {
            for index in 0..r.variations_per_frequency {
                let mut draw = Draw::new(spec.seed, VariationKind::Realistic, n_ch, index);
                let charges = algorithm_4_1(&mut draw, week, &points, p, n_ch);
                out.push(ChargeVariation {
                    kind: VariationKind::Realistic,
                    frequency: n_ch,
                    index,
                    charges,
                    n_routes,
                });
            }
        }
    }
    if let Some(x) = &spec.extended {
        check_range(
            x.frequencies,
            n_routes,
            "charging.extended.frequencies",
            "one charge per route end",
            &invalid,
        )?;
        // Results and the summary are keyed by (frequency, variation index): a frequency drawn
        // by both placements would pool two different distributions under one key.
        if let Some(r) = &spec.realistic {
            let lo = r.frequencies[0].max(x.frequencies[0]);
            let hi = r.frequencies[1].min(x.frequencies[1]);
            if lo <= hi {
                return Err(invalid(
                    "charging.extended.frequencies",
                    format!(
                        "[{}, {}] overlaps charging.realistic.frequencies [{}, {}] at {lo}-{hi} charges a week; the two placements must cover disjoint frequencies (their results are keyed by frequency and variation), e.g. extended from {}",
                        x.frequencies[0],
                        x.frequencies[1],
                        r.frequencies[0],
                        r.frequencies[1],
                        r.frequencies[1] + 1
                    ),
                ));
            }
        }
        let n_freq = x.frequencies[1] - x.frequencies[0] + 1;
        if !(n_freq..=100_000).contains(&x.variations) {
            return Err(invalid(
                "charging.extended.variations",
                format!(
                    "{} is outside the allowed range [{n_freq}, 100000] (at least one per frequency)",
                    x.variations
                ),
            ));
        }
        let drawn = x.variations as u64 * x.frequencies[1] as u64;
        if drawn > super::MAX_CHARGES_DRAWN {
            return Err(super::budget::too_many(
                file,
                "charging.extended.variations",
                format!("up to {drawn}"),
                super::MAX_CHARGES_DRAWN,
                "charges drawn over the variations",
            ));
        }
        let ends: Vec<usize> = (0..n_routes).collect();
        for (f, n_ch) in (x.frequencies[0]..=x.frequencies[1]).enumerate() {
            let count = x.variations / n_freq + usize::from(f < x.variations % n_freq);
            for index in 0..count {
                let mut draw = Draw::new(spec.seed, VariationKind::Extended, n_ch, index);
                let mut charges = draw.choose(&ends, n_ch);
                charges.sort_unstable();
                out.push(ChargeVariation {
                    kind: VariationKind::Extended,
                    frequency: n_ch,
                    index,
                    charges,
                    n_routes,
                });
            }
        }
    }
    Ok(out)
}

fn check_range(
    range: [usize; 2],
    max: usize,
    field: &str,
    why: &str,
    invalid: &dyn Fn(&str, String) -> CampaignError,
) -> Result<(), CampaignError> {
    for (i, v) in range.iter().enumerate() {
        if !(1..=max).contains(v) {
            return Err(invalid(
                &format!("{field}[{i}]"),
                format!("{v} is outside the allowed range [1, {max}] ({why})"),
            ));
        }
    }
    if range[0] > range[1] {
        return Err(invalid(
            field,
            format!(
                "[{}, {}]: the first must not exceed the second",
                range[0], range[1]
            ),
        ));
    }
    Ok(())
}

/// Table 4.3's sample: a charge at work on Monday and at home on Tuesday, three days driven.
pub fn sample(week: &Week) -> Option<ChargeVariation> {
    if week.days.len() < 3 {
        return None;
    }
    let points = day_points(week);
    let charges = vec![points[0].work?, points[1].home?];
    let third = &week.days[2];
    Some(ChargeVariation {
        kind: VariationKind::Sample,
        frequency: 2,
        index: 0,
        charges,
        n_routes: third.first + third.count,
    })
}
