//! phevlab's worker: a stateless pull loop. It claims a job (long-poll), runs it on its own rayon
//! pool while heartbeating the lease, and writes the result back with the lease token; network
//! faults and server errors are retried with jittered back-off within one time bound
//! ([`RetryPolicy`]); a stop request (SIGTERM) lets the running job finish within a grace period,
//! or else releases it to the queue. Nothing it keeps (the campaign specs it has fetched)
//! affects a result.
//!
//! A job fails, never the worker: a job that panics is caught and reported with its panic
//! message, and a job that needs more memory than the worker allows (`--max-job-mib`, by
//! default what the machine has free) is reported with both numbers before it starts; either
//! goes back to the queue for another worker (`RetryElsewhere`), and the coordinator fails it for
//! good once it failed the same way on several workers.

pub mod campaign_job;
pub mod execute;
/// The coordinator's HTTP client (`phevlab-client`), shared with the command line and Python.
pub use phevlab_client as client;

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use tokio::sync::{oneshot, watch};

use phevlab_protocol::queue::{CompleteRequest, FailDisposition, LeaseOutcome, LeasedJob};

pub mod memory;

use crate::client::{Client, ClientError};
use crate::execute::{JobError, SpecText};

/// A worker's settings.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// The coordinator's URL.
    pub coordinator: String,
    pub token: Option<String>,
    /// Threads of the worker's rayon pool (one job at a time uses them all).
    pub threads: usize,
    /// A pool shared with other workers of this process instead of one of `threads` threads:
    /// the embedded run's local workers share one pool of every core, so that the last job
    /// left gets them all rather than one worker's share.
    pub pool: Option<Arc<rayon::ThreadPool>>,
    /// Shown in the coordinator's logs.
    pub name: String,
    /// How long one claim waits for a job.
    pub claim_wait: Duration,
    /// Exit after this long without a job (pilot jobs); `None`: run until stopped.
    pub idle_exit: Option<Duration>,
    /// On a stop request, how long the running job may take before it is released.
    pub grace: Duration,
    /// How long claiming keeps trying an unreachable or failing coordinator before the worker
    /// exits with the error.
    pub claim_retry: RetryPolicy,
    /// Most memory one job may need (its estimate, `Campaign::resources`), bytes; a larger job
    /// is handed back for a bigger worker.
    pub max_job_bytes: u64,
}

impl WorkerConfig {
    pub fn new(coordinator: &str) -> Self {
        Self {
            coordinator: coordinator.to_owned(),
            token: None,
            threads: 1,
            pool: None,
            name: default_name(),
            claim_wait: Duration::from_secs(10),
            idle_exit: None,
            grace: Duration::from_secs(10),
            claim_retry: RetryPolicy::CLAIM,
            max_job_bytes: memory::default_job_budget(),
        }
    }
}

/// `host:pid`.
pub fn default_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_owned())
        .unwrap_or_else(|_| "host".to_owned());
    format!("{host}:{}", std::process::id())
}

/// What a worker did before it stopped.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WorkerStats {
    pub completed: u64,
    pub failed: u64,
    pub released: u64,
    /// Results the coordinator refused because the lease was no longer current.
    pub refused: u64,
    pub busy_s: f64,
}

/// Resolves once `stop` holds true.
async fn stopped(stop: &mut watch::Receiver<bool>) {
    if stop.wait_for(|s| *s).await.is_err() {
        // The sender is gone: nobody can ask this worker to stop any more.
        std::future::pending::<()>().await;
    }
}

/// Back-off before retry `try_number` (0 first): full jitter over an exponential window from
/// 200 ms doubling to 10 s, so workers that lost the coordinator together do not return
/// together.
fn backoff(try_number: u32) -> Duration {
    let window_ms = 200u64.saturating_mul(1 << try_number.min(6)).min(10_000);
    Duration::from_millis(window_ms / 2 + jitter(window_ms / 2 + 1))
}

/// A number in `0..bound` from the clock's low bits and a per-process counter: enough to
/// spread retries, not to be unpredictable.
fn jitter(bound: u64) -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static STATE: AtomicU64 = AtomicU64::new(0x9E37_79B9_7F4A_7C15);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos() as u64);
    let mut x =
        STATE.fetch_add(nanos | 1, Ordering::Relaxed) ^ (u64::from(std::process::id()) << 32);
    // splitmix64's finaliser
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (x ^ (x >> 31)) % bound.max(1)
}

/// How long a call keeps retrying a transient error: a coordinator that cannot be reached
/// (restarting, a network outage) and one that answers with a server error (a full disk, a
/// database that is away) are the same to a worker — the coordinator's side is unwell — and
/// are waited for up to `give_up_after`, with jittered back-off. Past it the call gives up with
/// the last error: a job then fails (attempt used, back-off on the coordinator) with the
/// reason, and a claim ends the worker.
#[derive(Debug, Clone, Copy)]
pub struct RetryPolicy {
    pub give_up_after: Duration,
}

impl RetryPolicy {
    /// Job calls (spec, complete, fail): an outage of up to 15 minutes costs no work.
    pub const CALL: RetryPolicy = RetryPolicy {
        give_up_after: Duration::from_secs(900),
    };
    /// Claims: an idle worker waits an hour for its coordinator to come back.
    pub const CLAIM: RetryPolicy = RetryPolicy {
        give_up_after: Duration::from_secs(3600),
    };
}

/// Calls `f` until it succeeds, is refused, or its transient errors pass `policy`'s bound; stops
/// early (`Ok(None)`) when `stop` becomes true.
async fn with_retry<T, F, Fut>(
    what: &str,
    stop: &mut watch::Receiver<bool>,
    policy: RetryPolicy,
    mut f: F,
) -> Result<Option<T>, ClientError>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<T, ClientError>>,
{
    let mut try_number = 0;
    let started = Instant::now();
    loop {
        let result = tokio::select! {
            r = f() => r,
            () = stopped(stop) => return Ok(None),
        };
        match result {
            Ok(v) => return Ok(Some(v)),
            Err(e) if e.is_transient() => {
                if started.elapsed() >= policy.give_up_after {
                    tracing::warn!(error = %e, "{what}: giving up after {:?}", policy.give_up_after);
                    return Err(e);
                }
                tracing::warn!(error = %e, "{what}: retrying");
                tokio::select! {
                    () = tokio::time::sleep(backoff(try_number)) => {}
                    () = stopped(stop) => return Ok(None),
                }
                try_number += 1;
            }
            Err(e) => return Err(e),
        }
    }
}

/// Runs the pull loop until `stop` becomes true (or the worker was idle for `idle_exit`).
pub async fn run(
    config: WorkerConfig,
    mut stop: watch::Receiver<bool>,
) -> anyhow::Result<WorkerStats> {
    let client = Client::new(&config.coordinator, config.token.clone())?;
    let pool = match &config.pool {
        Some(shared) => Arc::clone(shared),
        None => Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(config.threads.max(1))
                .build()
                .context("building the worker's thread pool")?,
        ),
    };
    let mut specs: HashMap<i64, SpecText> = HashMap::new();
    let mut stats = WorkerStats::default();
    let mut idle_since = Instant::now();
    loop {
        if *stop.borrow() {
            break;
        }
        let claimed = with_retry("claim", &mut stop, config.claim_retry, || {
            client.claim(&config.name, config.claim_wait)
        })
        .await
        .context("claiming a job")?;
        let job = match claimed {
            None => break,
            Some(None) => {
                if config
                    .idle_exit
                    .is_some_and(|limit| idle_since.elapsed() >= limit)
                {
                    tracing::info!("no job for {:?}: exiting", config.idle_exit);
                    break;
                }
                continue;
            }
            Some(Some(job)) => job,
        };
        let started = Instant::now();
        process(
            &client, &config, &pool, &mut specs, job, &mut stop, &mut stats,
        )
        .await?;
        stats.busy_s += started.elapsed().as_secs_f64();
        idle_since = Instant::now();
    }
    Ok(stats)
}

/// The spec of the job's campaign, fetched once.
async fn spec_for(
    client: &Client,
    specs: &mut HashMap<i64, SpecText>,
    job: &LeasedJob,
    stop: &mut watch::Receiver<bool>,
) -> Result<Option<SpecText>, ClientError> {
    if !execute::runner(job.kind).needs_spec() {
        return Ok(None);
    }
    if let Some(s) = specs.get(&job.campaign_id) {
        return Ok(Some(s.clone()));
    }
    let Some(bundle) = with_retry("fetch spec", stop, RetryPolicy::CALL, || {
        client.spec(job.campaign_id)
    })
    .await?
    else {
        return Ok(None);
    };
    let spec: SpecText = Arc::new(bundle);
    specs.insert(job.campaign_id, spec.clone());
    Ok(Some(spec))
}

async fn process(
    client: &Client,
    config: &WorkerConfig,
    pool: &Arc<rayon::ThreadPool>,
    specs: &mut HashMap<i64, SpecText>,
    job: LeasedJob,
    stop: &mut watch::Receiver<bool>,
    stats: &mut WorkerStats,
) -> anyhow::Result<()> {
    let job_id = job.job_id;
    let token = job.lease_token.clone();
    let spec = match spec_for(client, specs, &job, stop).await {
        Ok(s) => s,
        Err(e) => {
            report_failure(
                client,
                job_id,
                &token,
                &e.to_string(),
                FailDisposition::Retry,
                stop,
            )
            .await;
            stats.failed += 1;
            return Ok(());
        }
    };
    if execute::runner(job.kind).needs_spec() && spec.is_none() {
        // Stopped while fetching the spec.
        report_failure(
            client,
            job_id,
            &token,
            "worker stopping",
            FailDisposition::Release,
            stop,
        )
        .await;
        stats.released += 1;
        return Ok(());
    }
    let heartbeat = tokio::spawn(heartbeat_forever(
        client.clone(),
        job_id,
        token.clone(),
        Duration::from_millis((job.lease_ms / 3).max(50)),
        config.max_job_bytes,
    ));
    let (tx, mut rx) = oneshot::channel();
    let started = Instant::now();
    let budget = config.max_job_bytes;
    pool.spawn(move || {
        // A panic anywhere in the job (rayon re-raises its tasks' panics here) fails the job
        // with its message; the pool's thread and the worker go on.
        let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            execute::execute(&job, spec.as_ref(), budget)
        }));
        let _ =
            tx.send(ran.unwrap_or_else(|panic| Err(JobError::Elsewhere(panic_message(&*panic)))));
    });
    let outcome = tokio::select! {
        r = &mut rx => Some(r),
        () = stopped(stop) => {
            tracing::info!(job_id, "stop requested: finishing the running job within {:?}", config.grace);
            tokio::select! {
                r = &mut rx => Some(r),
                () = tokio::time::sleep(config.grace) => None,
            }
        }
    };
    heartbeat.abort();
    let duration_s = started.elapsed().as_secs_f64();
    // Reports go out even when stopping: a fresh receiver that never stops.
    let (_keep, mut never) = watch::channel(false);
    match outcome {
        None => {
            report_failure(
                client,
                job_id,
                &token,
                "worker stopped before the job finished",
                FailDisposition::Release,
                &mut never,
            )
            .await;
            stats.released += 1;
        }
        Some(Ok(Ok(result))) => {
            let body = CompleteRequest {
                lease_token: token.clone(),
                result,
                duration_s,
            };
            match with_retry("complete", &mut never, RetryPolicy::CALL, || {
                client.complete(job_id, &body)
            })
            .await
            {
                Ok(Some(LeaseOutcome::Accepted | LeaseOutcome::Duplicate)) | Ok(None) => {
                    stats.completed += 1
                }
                Err(e) => {
                    tracing::warn!(job_id, error = %e, "result refused");
                    stats.refused += 1;
                }
            }
        }
        Some(Ok(Err(e))) => {
            let disposition = match e {
                JobError::Permanent(_) => FailDisposition::Permanent,
                JobError::Transient(_) => FailDisposition::Retry,
                JobError::Elsewhere(_) => FailDisposition::RetryElsewhere,
            };
            report_failure(
                client,
                job_id,
                &token,
                &e.to_string(),
                disposition,
                &mut never,
            )
            .await;
            stats.failed += 1;
        }
        Some(Err(_)) => {
            // The pool dropped the job without an answer (it cannot, short of a bug in rayon).
            report_failure(
                client,
                job_id,
                &token,
                "the job ended in the worker without an answer",
                FailDisposition::RetryElsewhere,
                &mut never,
            )
            .await;
            stats.failed += 1;
        }
    }
    Ok(())
}

async fn report_failure(
    client: &Client,
    job_id: i64,
    token: &str,
    error: &str,
    disposition: FailDisposition,
    stop: &mut watch::Receiver<bool>,
) {
    if let Err(e) = with_retry("report failure", stop, RetryPolicy::CALL, || {
        client.fail(job_id, token, error, disposition)
    })
    .await
    {
        tracing::warn!(job_id, error = %e, "failure report refused");
    }
}

/// The text of a panic's payload (a `&str` or a `String`, as `panic!` makes them).
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    let text = panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_owned());
    format!("the job panicked in the worker: {text}")
}

/// Extends the lease every `every` until aborted, reporting the process's memory with it;
/// stops when the lease is no longer current.
async fn heartbeat_forever(
    client: Client,
    job_id: i64,
    token: String,
    every: Duration,
    memory_limit_bytes: u64,
) {
    loop {
        tokio::time::sleep(every).await;
        let memory = (memory::resident_bytes(), Some(memory_limit_bytes));
        match client.heartbeat(job_id, &token, memory).await {
            Ok(_) => {}
            Err(e) if e.is_transient() => tracing::warn!(job_id, error = %e, "heartbeat"),
            Err(e) => {
                tracing::warn!(job_id, error = %e, "lease lost; the result will be refused");
                return;
            }
        }
    }
}
