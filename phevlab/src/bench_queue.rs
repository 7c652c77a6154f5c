//! `phevlab bench queue`: the coordinator's claim rate. A `phevlab serve` child process on
//! loopback with a fresh SQLite file, a campaign of trivial jobs, and N concurrent worker loops
//! (each its own HTTP connection) doing claim → complete as fast as they can. Reports round
//! trips per second and the claim and completion latencies (p50, p99), and checks that every job
//! was completed exactly once.

use std::io::{BufRead as _, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context as _;

use shared::protocol::queue::{
    CampaignState, CompleteRequest, LeaseOutcome, TrivialJob, TrivialResult,
};
use worker::client::Client;

#[derive(Debug, clap::Args)]
pub struct QueueBenchArgs {
    /// Trivial jobs in the campaign.
    #[arg(long, default_value_t = 10_000, allow_negative_numbers = true, value_parser = |s: &str| crate::args::QUEUE_JOBS.parse(s).map(|n| n as u64))]
    pub jobs: u64,
    /// Concurrent worker loops.
    #[arg(long, default_value_t = 8, allow_negative_numbers = true, value_parser = |s: &str| crate::args::WORKERS.parse(s))]
    pub workers: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Child process killed when dropped.
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

pub fn run(args: QueueBenchArgs) -> anyhow::Result<()> {
    if !(1..=1_000_000).contains(&args.jobs) || !(1..=256).contains(&args.workers) {
        anyhow::bail!("--jobs must be within 1..=1000000 and --workers within 1..=256");
    }
    let dir = std::env::temp_dir().join(format!("phevlab-bench-queue-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut child = Command::new(std::env::current_exe()?)
        .args(["serve", "--test-jobs", "--listen", "127.0.0.1:0", "--db"])
        .arg(dir.join("queue.sqlite"))
        .env("RUST_LOG", "error")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting phevlab serve")?;
    let stdout = child.stdout.take().context("serve's stdout")?;
    let server = Child(child);
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line)?;
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .with_context(|| format!("no URL in serve's first line {line:?}"))?
        .to_owned();
    let load = crate::measure::load_average();
    let (server_cpu0, client_cpu0) = (
        crate::measure::cpu_s(server.0.id()),
        crate::measure::cpu_s(std::process::id()),
    );
    let mut report = crate::serve::runtime()?.block_on(drive(&url, &args))?;
    // CPU time of the drain and submit: the coordinator process and this one (the workers).
    let server_cpu = crate::measure::cpu_s(server.0.id())
        .zip(server_cpu0)
        .map(|(b, a)| b - a);
    let client_cpu = crate::measure::cpu_s(std::process::id())
        .zip(client_cpu0)
        .map(|(b, a)| b - a);
    report["coordinator_cpu_s"] = serde_json::json!(server_cpu);
    report["client_cpu_s"] = serde_json::json!(client_cpu);
    report["load_average"] = serde_json::json!(load);
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{} trivial jobs, {} concurrent workers on loopback, SQLite coordinator (separate process)",
            args.jobs, args.workers
        );
        println!(
            "submit (plan + insert):        {:8.3} s",
            report["submit_s"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "claim+complete round trips:    {:8.0} /s  ({} in {:.3} s)",
            report["round_trips_per_s"].as_f64().unwrap_or(f64::NAN),
            report["completed"],
            report["drain_s"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "claim latency p50 / p99:       {:8.3} / {:.3} ms",
            report["claim_p50_ms"].as_f64().unwrap_or(f64::NAN),
            report["claim_p99_ms"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "complete latency p50 / p99:    {:8.3} / {:.3} ms",
            report["complete_p50_ms"].as_f64().unwrap_or(f64::NAN),
            report["complete_p99_ms"].as_f64().unwrap_or(f64::NAN)
        );
        println!("every job done exactly once:   {}", report["exactly_once"]);
        let num = |k: &str| report[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "CPU (user + sys):              {:8.2} s coordinator, {:.2} s the client loops; {:.3} s wall; load average before {}",
            num("coordinator_cpu_s"),
            num("client_cpu_s"),
            num("submit_s") + num("drain_s"),
            report["load_average"].as_str().unwrap_or("?")
        );
    }
    Ok(())
}

async fn drive(url: &str, args: &QueueBenchArgs) -> anyhow::Result<serde_json::Value> {
    let client = Client::new(url, None)?;
    let t0 = Instant::now();
    let created = client
        .submit(&format!("trivial: {{name: bench, jobs: {}}}", args.jobs))
        .await?;
    let submit_s = t0.elapsed().as_secs_f64();
    let start = Instant::now();
    let mut tasks = Vec::new();
    for w in 0..args.workers {
        let c = Client::new(url, None)?;
        tasks.push(tokio::spawn(async move {
            let mut claims_ms = Vec::new();
            let mut completes_ms = Vec::new();
            let mut indices = Vec::new();
            loop {
                let t = Instant::now();
                let Some(job) = c.claim(&format!("bench{w}"), Duration::ZERO).await? else {
                    break;
                };
                claims_ms.push(t.elapsed().as_secs_f64() * 1e3);
                let payload: TrivialJob = serde_json::from_value(job.payload.clone())?;
                let result = TrivialResult {
                    index: payload.index,
                    value: payload.index * payload.index,
                };
                let body = CompleteRequest {
                    lease_token: job.lease_token.clone(),
                    result: serde_json::to_value(result)?,
                    duration_s: 0.0,
                };
                let t = Instant::now();
                let outcome = c.complete(job.job_id, &body).await?;
                completes_ms.push(t.elapsed().as_secs_f64() * 1e3);
                anyhow::ensure!(outcome == LeaseOutcome::Accepted, "completion {outcome:?}");
                indices.push(payload.index);
            }
            anyhow::Ok((claims_ms, completes_ms, indices))
        }));
    }
    let mut claims = Vec::new();
    let mut completes = Vec::new();
    let mut seen = vec![0u32; usize::try_from(args.jobs)?];
    for t in tasks {
        let (c, d, i) = t.await??;
        claims.extend(c);
        completes.extend(d);
        for index in i {
            seen[usize::try_from(index)?] += 1;
        }
    }
    let drain_s = start.elapsed().as_secs_f64();
    let status = client.status(created.id).await?;
    let exactly_once = seen.iter().all(|&n| n == 1)
        && status.state == CampaignState::Done
        && status.jobs.done == args.jobs;
    claims.sort_by(f64::total_cmp);
    completes.sort_by(f64::total_cmp);
    Ok(serde_json::json!({
        "jobs": args.jobs,
        "workers": args.workers,
        "submit_s": submit_s,
        "completed": completes.len(),
        "drain_s": drain_s,
        "round_trips_per_s": completes.len() as f64 / drain_s,
        "claim_p50_ms": percentile(&claims, 0.5),
        "claim_p99_ms": percentile(&claims, 0.99),
        "complete_p50_ms": percentile(&completes, 0.5),
        "complete_p99_ms": percentile(&completes, 0.99),
        "exactly_once": exactly_once,
    }))
}
