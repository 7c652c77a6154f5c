//! `phevlab serve` (the coordinator) and `phevlab work` (a worker): the service as separate
//! processes, for scale-out under a real scheduler (Slurm, systemd, Kubernetes).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context as _;
use clap::Args;
use tokio::sync::watch;

use coordinator::auth::Tokens;
use coordinator::store::LeasePolicy;
use coordinator::Config;

use crate::say;

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// SQLite database file (created if missing; reopening it resumes every campaign).
    #[arg(long)]
    pub db: PathBuf,
    /// Address to listen on. Without both tokens (PHEVLAB_SUBMIT_TOKEN, PHEVLAB_WORKER_TOKEN in
    /// the environment) only a loopback address is accepted.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: SocketAddr,
    /// A lease runs out this many seconds after a claim or heartbeat.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true, value_parser = |s: &str| crate::args::LEASE_S.parse(s))]
    pub lease_s: f64,
    /// Deliveries of a job before it fails for good.
    #[arg(long, default_value_t = 3, allow_negative_numbers = true, value_parser = |s: &str| crate::args::MAX_ATTEMPTS.parse(s).map(|n| n as u32))]
    pub max_attempts: u32,
    /// Back-off after a failed delivery: this many seconds, doubling, at most 60 s.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true, value_parser = |s: &str| crate::args::BACKOFF_S.parse(s))]
    pub backoff_s: f64,
    /// Request bodies over this many bytes are refused with 413.
    #[arg(long, default_value_t = coordinator::DEFAULT_MAX_BODY_BYTES, allow_negative_numbers = true, value_parser = |s: &str| crate::args::MAX_BODY_BYTES.parse(s))]
    pub max_body_bytes: usize,
    /// Most work one campaign may plan, in kernel evaluations (every state × control pair of
    /// every backward stage, and the forward passes, weighted as measured: about 1 ns each on
    /// one core); larger submissions are refused with 422 naming the grid.
    #[arg(long, default_value_t = coordinator::plan::DEFAULT_MAX_WORK, allow_negative_numbers = true, value_parser = |s: &str| crate::args::MAX_WORK.parse(s).map(|n| n as u64))]
    pub max_work: u64,
    /// Most memory one job may need, MiB (its estimate at planning: the tables it keeps and
    /// caches); a campaign with a larger job is refused with 422 naming the grid.
    #[arg(long, default_value_t = coordinator::plan::DEFAULT_MAX_JOB_BYTES >> 20, allow_negative_numbers = true, value_parser = |s: &str| crate::args::JOB_MIB.parse(s).map(|n| n as u64))]
    pub max_job_mib: u64,
    /// Most seconds planning one submission may take; beyond, it is stopped and refused (422).
    #[arg(long, default_value_t = coordinator::plan::DEFAULT_PLAN_TIME.as_secs_f64(), allow_negative_numbers = true, value_parser = |s: &str| crate::args::PLAN_S.parse(s))]
    pub max_plan_s: f64,
    /// Client connections kept open at once (lowered to what the descriptor limit allows);
    /// beyond, the one idle longest is closed.
    #[arg(long, default_value_t = coordinator::net::DEFAULT_MAX_CONNECTIONS, allow_negative_numbers = true, value_parser = |s: &str| crate::args::CONNECTIONS.parse(s))]
    pub max_connections: usize,
    /// Requests handled at once; beyond, 503 with Retry-After (`/healthz` is never refused).
    #[arg(long, default_value_t = coordinator::guard::DEFAULT_MAX_IN_FLIGHT, allow_negative_numbers = true, value_parser = |s: &str| crate::args::IN_FLIGHT.parse(s))]
    pub max_in_flight: usize,
    /// A job that fails the same way (it panicked, or needs more memory than a worker has) on
    /// this many workers is failed for good.
    #[arg(long, default_value_t = 2, allow_negative_numbers = true, value_parser = |s: &str| crate::args::SAME_FAILURE_WORKERS.parse(s).map(|n| n as u32))]
    pub same_failure_workers: u32,
    /// Accept `trivial:` test specs (jobs that sleep and square a number: the queue's load and
    /// fault tests). Off unless asked for.
    #[arg(long)]
    pub test_jobs: bool,
}

fn seconds_to_ms(name: &str, s: f64, range: std::ops::RangeInclusive<f64>) -> anyhow::Result<u64> {
    if !range.contains(&s) {
        anyhow::bail!(
            "--{name} {s} is outside the allowed range [{}, {}] s",
            range.start(),
            range.end()
        );
    }
    Ok((s * 1000.0).round() as u64)
}

pub fn policy(lease_s: f64, max_attempts: u32, backoff_s: f64) -> anyhow::Result<LeasePolicy> {
    if !(1..=100).contains(&max_attempts) {
        anyhow::bail!("--max-attempts {max_attempts} is outside the allowed range 1..=100");
    }
    Ok(LeasePolicy {
        lease_ms: seconds_to_ms("lease-s", lease_s, 0.2..=3600.0)?,
        max_attempts,
        backoff_base_ms: seconds_to_ms("backoff-s", backoff_s, 0.0..=600.0)?,
        backoff_max_ms: 60_000,
        same_failure_workers: 2,
    })
}

/// Logs to stderr at `default` unless `RUST_LOG` says otherwise.
pub fn init_logging(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// Resolves on SIGTERM or Ctrl-C.
pub async fn termination() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

pub fn run_serve(args: ServeArgs) -> anyhow::Result<()> {
    init_logging("info");
    let mut config = Config::new(args.db, args.listen);
    config.tokens = Tokens::from_env();
    config.policy = policy(args.lease_s, args.max_attempts, args.backoff_s)?;
    config.policy.same_failure_workers = args.same_failure_workers;
    config.max_body_bytes = args.max_body_bytes;
    config.limits = coordinator::PlanLimits {
        test_jobs: args.test_jobs,
        max_work: args.max_work,
        max_job_bytes: args.max_job_mib << 20,
        plan_time: Duration::from_secs_f64(args.max_plan_s),
    };
    config.connections.max_connections = args.max_connections;
    config.max_in_flight = args.max_in_flight;
    runtime()?.block_on(async move {
        let running = coordinator::start(config.clone(), termination()).await?;
        let open = if config.tokens.all_set() {
            ""
        } else {
            " (loopback only: no tokens configured)"
        };
        // One write, errors ignored: whoever started us may stop reading after the first line
        // (the URL), and a closed pipe must not stop the coordinator.
        let banner = format!(
            "phevlab coordinator listening on http://{addr}{open}\n\
             dashboard: http://{addr}/ui/ (sign in with the submit token, or PHEVLAB_READ_TOKEN \
             to watch only)\n\
             limits: {} connections, {} requests in flight, {} s to send a request's head\n",
            running.max_connections,
            config.max_in_flight,
            config.connections.header_read_timeout.as_secs(),
            addr = running.addr
        );
        use std::io::Write as _;
        let mut stdout = std::io::stdout().lock();
        let _ = stdout.write_all(banner.as_bytes());
        let _ = stdout.flush();
        drop(stdout);
        running.task.await.context("coordinator task")?
    })
}

#[derive(Debug, Args)]
pub struct WorkArgs {
    /// The coordinator's URL, e.g. http://127.0.0.1:8080.
    #[arg(long)]
    pub coordinator: String,
    /// A file holding the worker token (default: PHEVLAB_WORKER_TOKEN from the environment).
    /// Never on the command line, where every local user's `ps` shows it.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Refused: a token on the command line is visible to every local user.
    #[arg(long, hide = true)]
    pub token: Option<String>,
    /// Most memory one job may need, MiB; a larger job goes back to the queue for a worker with
    /// more (default: 80 % of the memory this machine has free, within its cgroup and ulimit).
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| crate::args::JOB_MIB.parse(s).map(|n| n as u64))]
    pub max_job_mib: Option<u64>,
    /// Threads of this worker's solver pool (default: every core of this machine, for one worker
    /// per machine; give fewer when several workers share one).
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| crate::args::THREADS.parse(s))]
    pub threads: Option<usize>,
    /// Exit after this many seconds without a job (pilot jobs under a scheduler).
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| crate::args::IDLE_EXIT_S.parse(s))]
    pub idle_exit_s: Option<f64>,
    /// On SIGTERM, let the running job finish for this many seconds before releasing it.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true, value_parser = |s: &str| crate::args::GRACE_S.parse(s))]
    pub grace_s: f64,
}

pub fn run_work(args: WorkArgs) -> anyhow::Result<()> {
    init_logging("info");
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get));
    if threads == 0 || threads > 1024 {
        anyhow::bail!("--threads {threads} is outside the allowed range 1..=1024");
    }
    let mut config = worker::WorkerConfig::new(&args.coordinator);
    config.token = token(
        args.token.as_deref(),
        args.token_file.as_deref(),
        "PHEVLAB_WORKER_TOKEN",
    )?;
    config.threads = threads;
    if let Some(mib) = args.max_job_mib {
        config.max_job_bytes = mib << 20;
    }
    config.idle_exit = args
        .idle_exit_s
        .map(|s| seconds_to_ms("idle-exit-s", s, 0.0..=86_400.0).map(Duration::from_millis))
        .transpose()?;
    config.grace = Duration::from_millis(seconds_to_ms("grace-s", args.grace_s, 0.0..=3600.0)?);
    runtime()?.block_on(async move {
        let (stop_tx, stop_rx) = watch::channel(false);
        tokio::spawn(async move {
            termination().await;
            tracing::info!("stop requested");
            let _ = stop_tx.send(true);
        });
        let stats = worker::run(config, stop_rx).await?;
        eprintln!(
            "worker done: {} completed, {} failed, {} released, {} refused, {:.1} s busy",
            stats.completed, stats.failed, stats.released, stats.refused, stats.busy_s
        );
        Ok(())
    })
}

#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The campaign spec (YAML or JSON); every file it names is sent with it.
    pub campaign: PathBuf,
    /// The coordinator's URL, e.g. http://127.0.0.1:8080.
    #[arg(long)]
    pub coordinator: String,
    /// A file holding the submit token (default: PHEVLAB_SUBMIT_TOKEN from the environment).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Refused: a token on the command line is visible to every local user.
    #[arg(long, hide = true)]
    pub token: Option<String>,
}

/// Largest token file read, bytes.
const MAX_TOKEN_FILE_BYTES: u64 = 4096;

/// A token from `--token-file` (its first line, trimmed) or else the environment variable
/// `env`; one given on the command line is refused, since `ps` shows it to every local user.
pub fn token(
    on_command_line: Option<&str>,
    file: Option<&std::path::Path>,
    env: &str,
) -> anyhow::Result<Option<String>> {
    if on_command_line.is_some() {
        anyhow::bail!(
            "--token: a token on the command line is visible to every local user (`ps`); put it \
             in {env} or in a file read with --token-file"
        );
    }
    if let Some(path) = file {
        let text = shared::files::read_regular_file_max(path, MAX_TOKEN_FILE_BYTES)
            .with_context(|| format!("--token-file {}", path.display()))?;
        let token = text.lines().next().unwrap_or("").trim().to_owned();
        if token.is_empty() {
            anyhow::bail!("--token-file {}: the file is empty", path.display());
        }
        return Ok(Some(token));
    }
    Ok(std::env::var(env).ok().filter(|t| !t.is_empty()))
}

/// `phevlab submit`: the spec and every file it names, posted as one bundle; prints the
/// campaign's id and URL.
pub fn run_submit(args: SubmitArgs) -> anyhow::Result<()> {
    let token = token(
        args.token.as_deref(),
        args.token_file.as_deref(),
        "PHEVLAB_SUBMIT_TOKEN",
    )?;
    let (_, bundle) = shared::campaign::Campaign::bundle_file(&args.campaign)?;
    let client = worker::client::Client::new(&args.coordinator, token)?;
    let created = runtime()?
        .block_on(client.submit_bundle(&bundle))
        .context("submitting the campaign")?;
    let base = args.coordinator.trim_end_matches('/');
    say!(
        "campaign {} ({}){}: {} jobs, {} files sent\n{base}/v1/campaigns/{}",
        created.id,
        created.name,
        if created.resumed { ", resumed" } else { "" },
        created.jobs.total(),
        bundle.files.len(),
        created.id
    );
    Ok(())
}
