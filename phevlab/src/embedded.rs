//! `phevlab run` through the service, embedded: a coordinator on loopback with a SQLite file, N
//! local workers pulling over HTTP, the campaign submitted through the same API users script
//! against, progress with an ETA, then the outputs fetched from the API into `--out`. Run again on
//! the same database, the coordinator recognises the identical spec and only the unfinished jobs
//! run.

use std::io::{IsTerminal as _, Write as _};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use tokio::sync::watch;

use coordinator::auth::Tokens;
use coordinator::Config;
use shared::protocol::queue::{CampaignBundle, CampaignState, CampaignStatus};
use worker::client::Client;

/// How the embedded service is set up.
#[derive(Debug, Clone)]
pub struct Embedded {
    pub db: PathBuf,
    pub workers: usize,
    pub threads: usize,
    pub lease_s: f64,
}

/// What an embedded run ends with.
#[derive(Debug, Clone)]
pub struct Finished {
    pub status: CampaignStatus,
    /// The output files the coordinator assembled, as (relative path, bytes).
    pub files: Vec<(String, Vec<u8>)>,
    pub summary: serde_json::Value,
    pub wall_s: f64,
}

/// Runs a campaign (its spec and every file it names) to completion on an embedded service and
/// fetches its outputs.
pub fn run(bundle: &CampaignBundle, setup: &Embedded) -> anyhow::Result<Finished> {
    crate::serve::runtime()?.block_on(run_async(bundle, setup))
}

async fn run_async(bundle: &CampaignBundle, setup: &Embedded) -> anyhow::Result<Finished> {
    let started = Instant::now();
    if let Some(parent) = setup.db.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    let mut config = Config::new(setup.db.clone(), "127.0.0.1:0".parse()?);
    config.policy = crate::serve::policy(setup.lease_s, 3, 1.0)?;
    // Fresh random tokens for this run alone: another local user cannot list, read or claim
    // anything of it although it listens on loopback.
    // The dashboard's read token: PHEVLAB_READ_TOKEN where set, else a fresh one printed with
    // the dashboard's address (on this user's terminal only; it reads, never changes anything).
    let read_from_env = std::env::var("PHEVLAB_READ_TOKEN")
        .ok()
        .filter(|t| !t.is_empty());
    let tokens = Tokens {
        submit: Some(coordinator::store::fresh_token()),
        worker: Some(coordinator::store::fresh_token()),
        read: Some(
            read_from_env
                .clone()
                .unwrap_or_else(coordinator::store::fresh_token),
        ),
        metrics: Some(coordinator::store::fresh_token()),
    };
    config.tokens = tokens.clone();
    let (shutdown_tx, shutdown_rx) = tokio::sync::oneshot::channel::<()>();
    let running = coordinator::start(config, async {
        let _ = shutdown_rx.await;
    })
    .await?;
    let url = format!("http://{}", running.addr);
    let client = Client::new(&url, tokens.submit.clone())?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut workers = Vec::new();
    // One solver pool for every local worker, as the in-process runner has: two jobs share the
    // cores while two run, and the last one left gets them all.
    let pool = std::sync::Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(setup.threads.max(1))
            .build()
            .context("building the local workers' thread pool")?,
    );
    for i in 0..setup.workers.max(1) {
        let mut w = worker::WorkerConfig::new(&url);
        w.token = tokens.worker.clone();
        w.threads = setup.threads.max(1);
        w.pool = Some(std::sync::Arc::clone(&pool));
        w.name = format!("{}-local{i}", worker::default_name());
        w.claim_wait = Duration::from_secs(1);
        workers.push(tokio::spawn(worker::run(w, stop_rx.clone())));
    }
    let created = client
        .submit_bundle(bundle)
        .await
        .context("submitting the campaign")?;
    if created.resumed {
        eprintln!(
            "resuming campaign {} ({}) in {}: {} of {} jobs already done",
            created.id,
            created.name,
            setup.db.display(),
            created.jobs.done,
            created.jobs.total()
        );
    } else {
        eprintln!(
            "campaign {} ({}): {} jobs on {} local workers sharing {} solver threads, database {}",
            created.id,
            created.name,
            created.jobs.total(),
            setup.workers.max(1),
            setup.threads.max(1),
            setup.db.display()
        );
    }
    eprintln!(
        "dashboard: {url}/ui/campaigns/{} (while this run lasts; read token: {})",
        created.id,
        if read_from_env.is_some() {
            "PHEVLAB_READ_TOKEN".to_owned()
        } else {
            tokens.read.clone().unwrap_or_default()
        }
    );
    let status = watch_progress(&client, created.id).await?;
    let _ = stop_tx.send(true);
    for w in workers {
        w.await.context("worker task")??;
    }
    let outcome = fetch_outputs(&client, created.id, &status).await;
    let _ = shutdown_tx.send(());
    running.task.await.context("coordinator task")??;
    let (summary, files) = outcome?;
    Ok(Finished {
        status,
        files,
        summary,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// Polls the campaign until nothing is queued or running, printing progress and ETA.
async fn watch_progress(client: &Client, id: i64) -> anyhow::Result<CampaignStatus> {
    let tty = std::io::stderr().is_terminal();
    let mut last_line = String::new();
    let mut last_print = Instant::now() - Duration::from_secs(60);
    loop {
        let status = client.status(id).await?;
        let j = status.jobs;
        let eta = status
            .eta_s
            .map_or_else(|| "ETA …".to_owned(), |s| format!("ETA {s:.0} s"));
        // By work (DP stages), not jobs: the first jobs are the largest.
        let percent = status.work.percent();
        let line = format!(
            "{percent:5.1} % done, {eta} — work {}/{} stage-equivalents, {}/{} jobs done, {} running, {} failed, {:.0} s elapsed",
            status.work.done,
            status.work.total,
            j.done,
            j.total(),
            j.running,
            j.failed,
            status.elapsed_s
        );
        let finished = !matches!(status.state, CampaignState::Queued | CampaignState::Running);
        if tty {
            eprint!("\r{line}\x1b[K");
        } else if finished || (line != last_line && last_print.elapsed() >= Duration::from_secs(5))
        {
            eprintln!("{line}");
            last_print = Instant::now();
        }
        last_line = line;
        if finished {
            if tty {
                eprintln!();
            }
            let _ = std::io::stderr().flush();
            return Ok(status);
        }
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
}

async fn fetch_outputs(
    client: &Client,
    id: i64,
    status: &CampaignStatus,
) -> anyhow::Result<(serde_json::Value, Vec<(String, Vec<u8>)>)> {
    if status.state != CampaignState::Done {
        let mut message = format!("campaign {id} ended {:?}", status.state);
        for f in &status.failures {
            message.push_str(&format!(
                "\n  job {} ({}) failed after {} attempt(s): {}",
                f.job_id, f.key, f.attempts, f.error
            ));
        }
        anyhow::bail!(message);
    }
    let summary = client.summary(id).await.context("fetching the summary")?;
    let names: Vec<String> = serde_json::from_str(
        &client
            .get_text(&format!("/v1/campaigns/{id}/files"))
            .await
            .context("listing the outputs")?,
    )
    .context("reading the output list")?;
    let mut files = Vec::with_capacity(names.len());
    for name in names {
        let bytes = client
            .get_bytes(&format!("/v1/campaigns/{id}/files/{name}"))
            .await
            .with_context(|| format!("fetching {name}"))?;
        files.push((name, bytes));
    }
    Ok((summary, files))
}

/// Writes fetched output files under `dir`.
pub fn write_files(dir: &Path, files: &[(String, Vec<u8>)]) -> anyhow::Result<()> {
    for (name, bytes) in files {
        let relative = Path::new(name);
        if relative.is_absolute()
            || relative
                .components()
                .any(|c| !matches!(c, std::path::Component::Normal(_)))
        {
            anyhow::bail!("the coordinator named an output file outside the folder: {name}");
        }
        let path = dir.join(relative);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
        }
        std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The campaign spec (YAML).
    pub campaign: PathBuf,
    /// Local workers (default: one per core).
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| crate::args::WORKERS.parse(s))]
    pub workers: Option<usize>,
    /// Solver threads, shared by the local workers (default: one per core).
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| crate::args::THREADS.parse(s))]
    pub threads: Option<usize>,
    /// The queue's SQLite file (default: `<out>/queue.sqlite`); the same file resumes.
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// Output folder: summary.json, variations.csv, regions.csv, sample.csv, figures/.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Run every job in this process without the service (rayon across `--workers` jobs): the
    /// baseline the service's overhead is measured against.
    #[arg(long)]
    pub in_process: bool,
    /// Print the plan (jobs, stages against a plain solve) and stop.
    #[arg(long)]
    pub dry_run: bool,
    /// With --in-process: a folder of region results by content key (`<key>.json`); regions
    /// found there are not solved again, and new ones are added, so campaigns sharing work share
    /// it.
    #[arg(long, requires = "in_process")]
    pub cache: Option<PathBuf>,
}

pub fn run_command(args: RunArgs) -> anyhow::Result<()> {
    if args.in_process || args.dry_run {
        return crate::run::run(crate::run::RunArgs {
            campaign: args.campaign,
            out: Some(args.out),
            jobs: args
                .workers
                .unwrap_or(shared::campaign::DEFAULT_JOBS_AT_ONCE),
            dry_run: args.dry_run,
            cache: args.cache,
        });
    }
    crate::serve::init_logging("warn");
    // The spec and every file it names, validated here (the same checks as the coordinator's):
    // the service and its workers read nothing from this disk.
    let (_, bundle) = shared::campaign::Campaign::bundle_file(&args.campaign)?;
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let workers = args.workers.unwrap_or(cores);
    let threads = args.threads.unwrap_or(cores);
    if !(1..=256).contains(&workers) || !(1..=1024).contains(&threads) {
        anyhow::bail!("--workers must be within 1..=256 and --threads within 1..=1024");
    }
    let setup = Embedded {
        db: args.db.unwrap_or_else(|| args.out.join("queue.sqlite")),
        workers,
        threads,
        lease_s: 30.0,
    };
    let finished = run(&bundle, &setup)?;
    write_files(&args.out, &finished.files)?;
    if finished.summary.get("cells").is_some() {
        print!("{}", summary_table(&finished.summary));
    } else {
        println!("{:#}", finished.summary);
    }
    let work = &finished.summary["work"];
    let stages = |k: &str| work[k].as_u64().unwrap_or(0);
    if work.is_object() {
        eprintln!(
            "done in {:.1} s: {} backward stages solved (plain {}, {:.1}× fewer), {} forward (plain {})",
            finished.wall_s,
            stages("backward_stages_solved"),
            stages("backward_stages_plain"),
            stages("backward_stages_plain") as f64 / stages("backward_stages_solved").max(1) as f64,
            stages("forward_stages_solved"),
            stages("forward_stages_plain"),
        );
    }
    eprintln!(
        "{} jobs in {:.1} s wall ({:.1} s of job time); wrote {}",
        finished.status.jobs.done,
        finished.wall_s,
        finished.status.job_time_s,
        args.out.display()
    );
    Ok(())
}

/// The summary as a table: per frequency and mode, the median (and range) of MPGe, the utility
/// factor, energy, fuel and battery energy. Read from the JSON, where a NaN (MPG of a week without
/// fuel) is `null`.
pub fn summary_table(summary: &serde_json::Value) -> String {
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let mut out = format!(
        "{}: {} variations over {} routes ({:.1} km a week)\n",
        summary["campaign"].as_str().unwrap_or("?"),
        summary["variations"],
        summary["routes"],
        num(&summary["week_distance_km"])
    );
    out.push_str(&format!(
        "{:>5} {:<15} {:>22} {:>7} {:>10} {:>8} {:>11} {:>10}\n",
        "freq",
        "mode",
        "MPGe median [min-max]",
        "UF",
        "energy MJ",
        "fuel g",
        "battery kWh",
        "MPGe gain"
    ));
    for c in summary["cells"]
        .as_array()
        .map(Vec::as_slice)
        .unwrap_or_default()
    {
        out.push_str(&format!(
            "{:>5} {:<15} {:>7.1} [{:>6.1}-{:>6.1}] {:>7.3} {:>10.2} {:>8.0} {:>11.3} {:>8.1} %\n",
            c["frequency"].as_u64().unwrap_or(0),
            c["mode"].as_str().unwrap_or("?"),
            num(&c["mpge"]["median"]),
            num(&c["mpge"]["min"]),
            num(&c["mpge"]["max"]),
            num(&c["utility_factor"]["median"]),
            num(&c["energy_mj"]["median"]),
            num(&c["fuel_g"]["median"]),
            num(&c["battery_kwh"]["median"]),
            num(&c["mpge_gain_percent"]["median"])
        ));
    }
    out
}
