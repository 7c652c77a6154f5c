//! Random and mutated specs never panic the planner, never answer as a server fault, and are
//! answered quickly: a seeded mutation generator (ChaCha8, so a failing case is reproducible from
//! its number) rewrites the shipped campaigns' numbers with hostile values (overflowing, non-finite,
//! tiny steps, huge counts, wrong types), deletes, repeats and truncates lines, and sprays bytes.

use std::time::{Duration, Instant};

use rand_chacha::rand_core::{RngCore as _, SeedableRng as _};

use coordinator::error::AppError;
use coordinator::plan::{plan, PlanLimits};
use phevlab_campaign::PlanBudget;
use phevlab_protocol::queue::{CampaignBundle, SpecFormat};

const SEEDS: [&str; 3] = [
    include_str!("../../campaigns/quick.yaml"),
    include_str!("../../campaigns/thesis-coarse.yaml"),
    "trivial: {name: t, jobs: 3, work_ms: 1, fail: [1]}\n",
];

const HOSTILE: [&str; 20] = [
    "0",
    "-1",
    "1e999",
    "-1e999",
    ".nan",
    ".inf",
    "18446744073709551616",
    "9223372036854775807",
    "4611686018427387904",
    "1000000000000",
    "1e-300",
    "0.000001",
    "2^62",
    "[]",
    "{}",
    "~",
    "\"x\"",
    "[1, 2, 3]",
    "*a",
    "&a 1",
];

fn pick(rng: &mut rand_chacha::ChaCha8Rng, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

/// Positions of the numbers in `text` (runs of digits, `.`, `-`, `e`).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit() {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || b".eE-".contains(&bytes[i])) {
                i += 1;
            }
            out.push((start, i));
        } else {
            i += 1;
        }
    }
    out
}

fn mutate(rng: &mut rand_chacha::ChaCha8Rng, text: &str) -> String {
    let mut text = text.to_owned();
    for _ in 0..=pick(rng, 3) {
        match pick(rng, 6) {
            0 | 1 => {
                let spots = numbers(&text);
                if let Some(&(a, b)) = spots.get(pick(rng, spots.len())) {
                    text.replace_range(a..b, HOSTILE[pick(rng, HOSTILE.len())]);
                }
            }
            2 => {
                let mut lines: Vec<&str> = text.lines().collect();
                if !lines.is_empty() {
                    lines.remove(pick(rng, lines.len()));
                }
                text = lines.join("\n");
            }
            3 => {
                let lines: Vec<&str> = text.lines().collect();
                let i = pick(rng, lines.len());
                let mut out: Vec<&str> = lines.clone();
                if let Some(line) = lines.get(i) {
                    out.insert(i, line);
                }
                text = out.join("\n");
            }
            4 => {
                let cut = pick(rng, text.len() + 1);
                let cut = (0..=cut)
                    .rev()
                    .find(|&c| text.is_char_boundary(c))
                    .unwrap_or(0);
                text.truncate(cut);
            }
            _ => {
                let at = pick(rng, text.len() + 1);
                let at = (0..=at)
                    .rev()
                    .find(|&c| text.is_char_boundary(c))
                    .unwrap_or(0);
                let alphabet = b"{}[]:,&*!|>'\"\t\n\x01#%@`- azZ09";
                let junk: String = (0..1 + pick(rng, 8))
                    .map(|_| char::from(alphabet[pick(rng, alphabet.len())]))
                    .collect();
                text.insert_str(at, &junk);
            }
        }
    }
    text
}

#[test]
fn mutated_specs_are_refused_as_client_errors_or_planned_never_a_panic_or_a_5xx() {
    let limits = PlanLimits {
        test_jobs: true,
        ..PlanLimits::default()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
    let cases = 240;
    let mut counts = [0usize; 3];
    let mut slowest = Duration::ZERO;
    for case in 0..cases {
        let seed = SEEDS[case % SEEDS.len()];
        let text = mutate(&mut rng, seed);
        let format = if pick(&mut rng, 4) == 0 {
            SpecFormat::Json
        } else {
            SpecFormat::Yaml
        };
        let bundle = CampaignBundle {
            spec: text.clone(),
            format,
            source: "mutated.yaml".into(),
            files: Default::default(),
        };
        let started = Instant::now();
        // The coordinator's own budget stops any plan that would run long (422).
        let budget = PlanBudget::new(
            Duration::from_secs(5),
            std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
        );
        let outcome = std::panic::catch_unwind(|| plan(&bundle, &limits, &budget));
        let took = started.elapsed();
        slowest = slowest.max(took);
        let outcome = outcome.unwrap_or_else(|_| panic!("case {case} panicked on:\n{text}"));
        match outcome {
            Ok(planned) => {
                counts[0] += 1;
                assert!(planned.jobs.len() <= 1_000_000, "case {case}");
            }
            Err(AppError::Malformed { .. }) => counts[1] += 1,
            Err(AppError::Invalid { .. }) => counts[2] += 1,
            Err(other) => panic!("case {case}: not a client error: {other:?}\n{text}"),
        }
        assert!(
            took < Duration::from_secs(10),
            "case {case} took {took:?}:\n{text}"
        );
    }
    println!(
        "{cases} mutated specs: {} planned, {} malformed (400), {} invalid (422); slowest {:.0} ms",
        counts[0],
        counts[1],
        counts[2],
        slowest.as_secs_f64() * 1e3
    );
    assert!(counts[1] > 0 && counts[2] > 0, "{counts:?}");
}
