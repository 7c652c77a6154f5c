//! Prometheus text exposition (format 0.0.4) of the queue: depth by state from the store, and
//! counters and a job-duration histogram kept in memory since the process started. Written by
//! hand: a dozen lines do not justify a metrics crate and its global registry.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use crate::net::ConnStats;
use crate::store::QueueGauges;

/// Upper bounds (s) of the job-duration histogram's buckets.
const DURATION_BUCKETS_S: [f64; 11] =
    [0.01, 0.05, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0, 60.0, 300.0];

#[derive(Debug, Default)]
pub struct Metrics {
    pub claims: AtomicU64,
    pub empty_claims: AtomicU64,
    pub completions: AtomicU64,
    pub duplicate_completions: AtomicU64,
    pub stale_lease_refusals: AtomicU64,
    pub failures_reported: AtomicU64,
    pub lease_expiries: AtomicU64,
    /// Completions refused because their result does not answer the job (400).
    pub results_refused: AtomicU64,
    /// Submissions refused or cancelled while planning (a limit, the budget, a client gone).
    pub plans_refused: AtomicU64,
    pub plans_cancelled: AtomicU64,
    /// The accept loop's counters.
    pub connections: Arc<ConnStats>,
    durations: Mutex<Histogram>,
}

#[derive(Debug, Default)]
struct Histogram {
    counts: [u64; DURATION_BUCKETS_S.len()],
    count: u64,
    sum_s: f64,
}

impl Metrics {
    pub fn inc(counter: &AtomicU64, by: u64) {
        counter.fetch_add(by, Ordering::Relaxed);
    }

    pub fn observe_job_duration(&self, duration_s: f64) {
        if !duration_s.is_finite() || duration_s < 0.0 {
            return;
        }
        let mut h = self
            .durations
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        for (bound, count) in DURATION_BUCKETS_S.iter().zip(h.counts.iter_mut()) {
            if duration_s <= *bound {
                *count += 1;
            }
        }
        h.count += 1;
        h.sum_s += duration_s;
    }

    /// The exposition text.
    pub fn render(&self, gauges: &QueueGauges) -> String {
        let mut out = String::new();
        out.push_str("# HELP phevlab_queue_jobs Jobs in the queue by state.\n");
        out.push_str("# TYPE phevlab_queue_jobs gauge\n");
        for (state, n) in [
            ("queued", gauges.queued),
            ("running", gauges.running),
            ("done", gauges.done),
            ("failed", gauges.failed),
        ] {
            let _ = writeln!(out, "phevlab_queue_jobs{{state=\"{state}\"}} {n}");
        }
        for (name, help, counter) in [
            ("phevlab_claims_total", "Jobs leased to workers.", &self.claims),
            ("phevlab_empty_claims_total", "Claims that found no job before their wait ran out.", &self.empty_claims),
            ("phevlab_completions_total", "Completions accepted.", &self.completions),
            ("phevlab_duplicate_completions_total", "Repeated completions of the same delivery (no-ops).", &self.duplicate_completions),
            ("phevlab_stale_lease_refusals_total", "Heartbeats, completions and failures refused for a lease token that is not current.", &self.stale_lease_refusals),
            ("phevlab_failures_reported_total", "Failures and releases reported by workers.", &self.failures_reported),
            ("phevlab_lease_expiries_total", "Leases that ran out and were re-queued or failed.", &self.lease_expiries),
            ("phevlab_results_refused_total", "Completions refused because the result does not answer its job.", &self.results_refused),
            ("phevlab_plans_refused_total", "Submissions refused while planning (a limit or the planning budget).", &self.plans_refused),
            ("phevlab_plans_cancelled_total", "Plannings stopped because the submitter went away.", &self.plans_cancelled),
            ("phevlab_connections_accepted_total", "Connections accepted.", &self.connections.accepted),
            ("phevlab_connections_evicted_total", "Idle connections closed to make room for a new one.", &self.connections.evicted),
            ("phevlab_connections_refused_total", "Connections answered 503 because every open one was busy.", &self.connections.refused),
            ("phevlab_connections_idle_closed_total", "Connections closed for idling past the idle timeout.", &self.connections.idle_closed),
            ("phevlab_accept_errors_total", "Errors of the accept loop (descriptors exhausted, resets).", &self.connections.accept_errors),
        ] {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} counter\n{name} {}", counter.load(Ordering::Relaxed));
        }
        let _ = writeln!(
            out,
            "# HELP phevlab_connections_open Client connections open.\n# TYPE phevlab_connections_open gauge\nphevlab_connections_open {}",
            self.connections.open.load(Ordering::Relaxed)
        );
        let h = self
            .durations
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        out.push_str("# HELP phevlab_job_duration_seconds Compute time of completed jobs as workers measured it.\n");
        out.push_str("# TYPE phevlab_job_duration_seconds histogram\n");
        for (bound, count) in DURATION_BUCKETS_S.iter().zip(h.counts.iter()) {
            let _ = writeln!(
                out,
                "phevlab_job_duration_seconds_bucket{{le=\"{bound}\"}} {count}"
            );
        }
        let _ = writeln!(
            out,
            "phevlab_job_duration_seconds_bucket{{le=\"+Inf\"}} {}",
            h.count
        );
        let _ = writeln!(out, "phevlab_job_duration_seconds_sum {}", h.sum_s);
        let _ = writeln!(out, "phevlab_job_duration_seconds_count {}", h.count);
        out
    }
}
