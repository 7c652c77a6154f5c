//! `phevlab bench campaign`: one campaign run twice in one process — in process (rayon across
//! jobs, `phevlab run --in-process`) and through the embedded service (coordinator on loopback,
//! local workers over HTTP, `phevlab run`) — with wall time, CPU time (user + system of this
//! process, which holds the coordinator and the workers too), work per second and the load
//! average for each, their ratio, and whether the two summaries agree number for number.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context as _;
use shared::campaign::{Campaign, JobSpec};

use crate::embedded::Embedded;
use crate::measure::{load_average, own_cpu_s};
use crate::say;

#[derive(Debug, clap::Args)]
pub struct CampaignBenchArgs {
    /// The campaign spec (YAML).
    #[arg(default_value = "campaigns/quick.yaml")]
    pub campaign: PathBuf,
    /// Jobs at once in process, and local workers of the service (default: one per core); both
    /// share one pool of one thread per core.
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| crate::args::WORKERS.parse(s))]
    pub workers: Option<usize>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One of the two runs.
#[derive(Debug, Clone, serde::Serialize)]
struct Measured {
    wall_s: f64,
    cpu_s: f64,
    /// Backward-stage equivalents of the plan (`JobSpec::work`) per wall second.
    work_per_s: f64,
    load_average_before: String,
    load_average_after: String,
}

fn measure(
    work: u64,
    f: impl FnOnce() -> anyhow::Result<serde_json::Value>,
) -> anyhow::Result<(Measured, serde_json::Value)> {
    let load_average_before = load_average();
    let cpu0 = own_cpu_s();
    let started = Instant::now();
    let summary = f()?;
    let wall_s = started.elapsed().as_secs_f64();
    Ok((
        Measured {
            wall_s,
            cpu_s: own_cpu_s() - cpu0,
            work_per_s: work as f64 / wall_s,
            load_average_before,
            load_average_after: load_average(),
        },
        summary,
    ))
}

pub fn run(args: CampaignBenchArgs) -> anyhow::Result<()> {
    let campaign = Campaign::from_file(&args.campaign)?;
    let work: u64 = campaign.plan().iter().map(JobSpec::work).sum();
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let workers = args.workers.unwrap_or(cores);
    let dir = std::env::temp_dir().join(format!("phevlab-bench-campaign-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    eprintln!(
        "bench campaign: {} ({} jobs, {work} backward-stage equivalents) in process, then through the embedded service; {workers} jobs at once on {cores} threads",
        campaign.file.name,
        campaign.plan().len()
    );
    let in_process_out = dir.join("in-process");
    let (in_process, in_summary) = measure(work, || {
        crate::run::run(crate::run::RunArgs {
            campaign: args.campaign.clone(),
            out: Some(in_process_out.clone()),
            jobs: workers,
            dry_run: false,
            cache: None,
        })?;
        let text = std::fs::read_to_string(in_process_out.join("summary.json"))?;
        Ok(serde_json::from_str(&text)?)
    })?;
    let (_, bundle) = Campaign::bundle_file(&args.campaign)?;
    let setup = Embedded {
        db: dir.join("queue.sqlite"),
        workers,
        threads: cores,
        lease_s: 30.0,
    };
    let (service, service_summary) =
        measure(work, || Ok(crate::embedded::run(&bundle, &setup)?.summary))?;
    let _ = std::fs::remove_dir_all(&dir);
    // The summaries' numbers (the work counters aside, which the service sums per job the same
    // way) must agree: same jobs, same solver.
    let agree = in_summary.get("cells") == service_summary.get("cells");
    let ratio = |f: fn(&Measured) -> f64| f(&service) / f(&in_process);
    let out = serde_json::json!({
        "campaign": campaign.file.name,
        "work": work,
        "workers": workers,
        "threads": cores,
        "in_process": in_process,
        "service": service,
        "service_over_in_process": {"wall": ratio(|m| m.wall_s), "cpu": ratio(|m| m.cpu_s)},
        "summaries_agree": agree,
    });
    if args.json {
        say!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        say!(
            "{}: {work} backward-stage equivalents, {workers} jobs at once on {cores} threads",
            campaign.file.name
        );
        say!("                wall s    CPU s   work/s   load before → after");
        for (name, m) in [("in process", &in_process), ("service", &service)] {
            say!(
                "  {name:<11} {:>8.1} {:>8.1} {:>8.0}   {} → {}",
                m.wall_s,
                m.cpu_s,
                m.work_per_s,
                m.load_average_before,
                m.load_average_after
            );
        }
        say!(
            "  service / in process: wall {:.3}, CPU {:.3}; summaries {}",
            ratio(|m| m.wall_s),
            ratio(|m| m.cpu_s),
            if agree {
                "agree number for number"
            } else {
                "DIFFER"
            }
        );
    }
    if !agree {
        anyhow::bail!("the service's summary differs from the in-process one");
    }
    Ok(())
}
