//! `phevlab run <campaign.yaml> --out <dir>`: plan → execute every job in this process (rayon
//! across jobs) → assemble → write, with progress (a bar with ETA on a terminal, plain lines
//! otherwise).

use std::collections::HashSet;
use std::io::IsTerminal;
use std::path::Path;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use shared::campaign::{Campaign, JobResult, JobSpec, RegionResult};

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The campaign spec (YAML), e.g. campaigns/quick.yaml.
    pub(crate) campaign: PathBuf,
    /// Output folder: summary.json, variations.csv, regions.csv, sample.csv, figures/
    /// (default: `out/<campaign name>`).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Jobs run at once (each also uses rayon inside); default 2.
    #[arg(long, default_value_t = shared::campaign::DEFAULT_JOBS_AT_ONCE)]
    pub(crate) jobs: usize,
    /// Print the plan (jobs, stages against a plain solve) and stop.
    #[arg(long)]
    pub(crate) dry_run: bool,
    /// A folder of region results by content key (`<key>.json`): regions found there are not
    /// solved again, and new ones are added. Campaigns sharing work share it.
    #[arg(long)]
    pub(crate) cache: Option<PathBuf>,
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let campaign = Campaign::from_file(&args.campaign)?;
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(&campaign.file.name));
    let cached = match &args.cache {
        Some(dir) => read_cache(&campaign, dir)?,
        None => Vec::new(),
    };
    let known: HashSet<String> = cached.iter().map(|r| r.key.clone()).collect();
    if !cached.is_empty() {
        eprintln!("{} region results from the cache", cached.len());
    }
    let jobs = campaign.plan_excluding(&known);
    let total: u64 = jobs.iter().map(JobSpec::work).sum();
    eprintln!(
        "{}: {} variations × {} modes over {} routes ({:.1} km); {} jobs, {} backward stages (a plain solve: {}), {} forward stages (plain: {})",
        campaign.file.name,
        campaign.variations.len(),
        campaign.modes().len(),
        campaign.week.routes.len(),
        campaign.course.length_m() / 1e3,
        jobs.len(),
        jobs.iter().map(|j| j.backward_stages).sum::<u64>(),
        campaign.plain_stages().0,
        jobs.iter().map(|j| j.forward_stages).sum::<u64>(),
        campaign.plain_stages().1,
    );
    if args.dry_run {
        for job in &jobs {
            println!(
                "{} {:>15} regions {:>4} backward {:>7} forward {:>8}",
                &job.key[..12],
                job.mode.as_str(),
                job.regions.len(),
                job.backward_stages,
                job.forward_stages
            );
        }
        let works: Vec<u64> = jobs.iter().map(JobSpec::work).collect();
        let largest = works.iter().copied().max().unwrap_or(0);
        eprintln!(
            "largest job: {:.1} % of the work ({largest} of {total} backward-stage equivalents)",
            100.0 * largest as f64 / total.max(1) as f64
        );
        // What a coordinator checks against its --max-work and --max-job-mib.
        let needs: Vec<_> = jobs.iter().map(|j| campaign.resources(j)).collect();
        let evaluations: u64 = needs.iter().map(|n| n.work).sum();
        let memory = needs.iter().map(|n| n.memory_bytes).max().unwrap_or(0);
        eprintln!(
            "budgets: {evaluations:.3e} kernel evaluations (a coordinator's --max-work; default {:.0e}), largest job {} MiB (--max-job-mib; default {})",
            coordinator::plan::DEFAULT_MAX_WORK as f64,
            memory.div_ceil(1 << 20),
            coordinator::plan::DEFAULT_MAX_JOB_BYTES >> 20
        );
        let cost = calibrate(&campaign)?;
        eprintln!(
            "calibrated on {} stages spread along this campaign's course with {} threads: {:.3} ms a backward stage, {:.3} ms a forward stage (passes run at once; load average {})",
            cost.stages,
            cost.threads,
            cost.backward_s * 1e3,
            cost.forward_s * 1e3,
            crate::measure::load_average()
        );
        let seconds: Vec<f64> = jobs.iter().map(|j| cost.job_s(j)).collect();
        let alone = seconds.iter().sum::<f64>();
        for n in WORKERS {
            let makespan = makespan(&seconds, n);
            eprintln!(
                "  {n:>3} workers: makespan ≈ {makespan:.0} s with {} threads each, {:.1}× one worker (largest first, in plan order)",
                cost.threads,
                alone / makespan.max(1e-9)
            );
        }
        eprintln!(
            "max_job_percent (cut jobs for more workers; every result the same bit for bit):"
        );
        eprintln!(
            "  {:>7} {:>5} {:>10} {:>8} {:>8}   makespan s at {}",
            "percent",
            "jobs",
            "work",
            "+work",
            "largest",
            WORKERS.map(|n| n.to_string()).join("/")
        );
        let mut options: Vec<Option<f64>> = vec![None, Some(8.0), Some(6.0), Some(5.0)];
        if !options.contains(&campaign.file.max_job_percent) {
            options.push(campaign.file.max_job_percent);
        }
        let plans: Vec<(Option<f64>, Vec<JobSpec>)> = options
            .into_iter()
            .map(|percent| (percent, campaign.plan_split(&known, percent)))
            .collect();
        // The first option is no split: the least work, which the others are compared with.
        let whole: u64 = plans[0].1.iter().map(JobSpec::work).sum();
        for (percent, plan) in plans {
            let work: u64 = plan.iter().map(JobSpec::work).sum();
            let largest = plan.iter().map(JobSpec::work).max().unwrap_or(0);
            let seconds: Vec<f64> = plan.iter().map(|j| cost.job_s(j)).collect();
            let spans: Vec<String> = WORKERS
                .map(|n| format!("{:.0}", makespan(&seconds, n)))
                .to_vec();
            eprintln!(
                "  {:>7} {:>5} {:>10} {:>7.1}% {:>7.1}%   {}{}",
                percent.map_or("none".to_owned(), |p| p.to_string()),
                plan.len(),
                work,
                100.0 * (work as f64 / whole.max(1) as f64 - 1.0),
                100.0 * largest as f64 / work.max(1) as f64,
                spans.join("/"),
                if percent == campaign.file.max_job_percent {
                    "   (this file)"
                } else {
                    ""
                }
            );
        }
        return Ok(());
    }
    let progress = Progress::new(total);
    let outputs = campaign.run_in_process(
        &jobs,
        &cached,
        args.jobs,
        |job, result| -> anyhow::Result<()> {
            if let Some(dir) = &args.cache {
                write_cache(dir, result)?;
            }
            progress.done(job, result);
            Ok(())
        },
    )?;
    progress.finish();
    outputs.write(&out_dir)?;
    let w = &outputs.summary.work;
    let fewer = if w.backward_stages_solved == 0 {
        "every region from the cache".to_owned()
    } else {
        format!(
            "{:.1}× fewer",
            w.backward_stages_plain as f64 / w.backward_stages_solved as f64
        )
    };
    eprintln!(
        "done in {:.1} s: {} backward stages solved (plain {}, {fewer}), {} forward (plain {}); wrote {}",
        started.elapsed().as_secs_f64(),
        w.backward_stages_solved,
        w.backward_stages_plain,
        w.forward_stages_solved,
        w.forward_stages_plain,
        out_dir.display()
    );
    Ok(())
}

/// Seconds per backward stage of this campaign's problems on this machine's threads, from one
/// backward pass over the first stages of its course (at most 300, ending at rest): the stage
/// counts' unit, measured. Returns (seconds per stage, threads, stages sampled).
/// Worker counts the dry run predicts a makespan for.
const WORKERS: [usize; 5] = [1, 2, 8, 32, 128];

/// What one stage costs on this machine, measured on the campaign's own course.
struct StageCost {
    backward_s: f64,
    /// Per forward stage with the pool's threads shared by forward passes run at once, as a
    /// job's passes are.
    forward_s: f64,
    threads: usize,
    stages: usize,
}

impl StageCost {
    /// A job's predicted time on one worker with this machine's threads.
    fn job_s(&self, job: &JobSpec) -> f64 {
        job.backward_stages as f64 * self.backward_s + job.forward_stages as f64 * self.forward_s
    }
}

/// Times backward passes over four slices of 75 stages spread along the campaign's course
/// (each slice's end made a stop; a stage's cost depends on how many speeds its limits allow, so
/// one place would not do), then forward passes over them from several SoCs at once on the pool.
fn calibrate(campaign: &Campaign) -> anyhow::Result<StageCost> {
    use rayon::prelude::*;
    const SLICES: usize = 4;
    let total = campaign.course.n_stages();
    let n = (total.min(300) / SLICES).max(1);
    let threads = rayon::current_num_threads();
    // Starts from full down towards SoC_T, two passes per thread, the same for every slice.
    let soc_terminal = campaign.scenario.cost().soc_terminal;
    let passes = threads.max(2) * 2;
    let socs: Vec<f64> = (0..passes)
        .map(|i| {
            let f = i as f64 / passes as f64;
            campaign.soc_full - f * (campaign.soc_full - soc_terminal)
        })
        .collect();
    let (mut backward_s, mut forward_s, mut stages) = (0.0, 0.0, 0);
    for k in 0..SLICES {
        let start = k * (total - n) / (SLICES - 1);
        let mut course = campaign.course.slice(start, start + n);
        if let Some(end) = course.limit_mps.last_mut() {
            *end = 0.0;
        }
        let problem = campaign.scenario.problem(course);
        let started = Instant::now();
        let ctg = shared::dp::backward(
            &problem,
            shared::dp::Terminal::SocAtLeast(problem.cost.soc_terminal),
            shared::dp::Storage::All,
        )
        .context("calibrating the cost of a stage")?;
        backward_s += started.elapsed().as_secs_f64();
        let started = Instant::now();
        socs.par_iter()
            .map(|&soc| shared::dp::forward_from(&problem, &ctg, 0, (soc, 0.0), &[]).map(|_| ()))
            .collect::<Result<Vec<()>, _>>()
            .context("calibrating the cost of a forward stage")?;
        forward_s += started.elapsed().as_secs_f64() / socs.len() as f64;
        stages += n;
    }
    Ok(StageCost {
        backward_s: backward_s / stages as f64,
        forward_s: forward_s / stages as f64,
        threads,
        stages,
    })
}

/// The finish time of jobs taking `seconds` (in plan order, largest first) on `n` workers that
/// each take the next job when free, as the coordinator hands them out.
fn makespan(seconds: &[f64], n: usize) -> f64 {
    let mut free_at = vec![0.0f64; n.max(1)];
    for &s in seconds {
        if let Some(slot) = free_at.iter_mut().min_by(|a, b| a.total_cmp(b)) {
            *slot += s;
        }
    }
    free_at.into_iter().fold(0.0, f64::max)
}

/// A bar with ETA on a terminal, else one line per finished job.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: u64,
    done: AtomicU64,
    jobs_done: AtomicU64,
    started: Instant,
}

impl Progress {
    fn new(total: u64) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(total);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:40}] {percent:>3}% stages  ETA {eta}  {msg}",
                )
                .expect("a valid template")
                .progress_chars("=> "),
            );
            bar
        });
        Progress {
            bar,
            total,
            done: AtomicU64::new(0),
            jobs_done: AtomicU64::new(0),
            started: Instant::now(),
        }
    }
    fn done(&self, job: &JobSpec, result: &JobResult) {
        let work = job.work();
        let done = self.done.fetch_add(work, Ordering::Relaxed) + work;
        let jobs = self.jobs_done.fetch_add(1, Ordering::Relaxed) + 1;
        let msg = format!(
            "job {jobs}: {} regions ending at route {}",
            job.mode.as_str(),
            job.regions.last().map_or(0, |r| r.end)
        );
        match &self.bar {
            Some(bar) => {
                bar.set_position(done);
                bar.set_message(msg);
            }
            None => {
                let elapsed = self.started.elapsed().as_secs_f64();
                let eta = elapsed * (self.total.saturating_sub(done)) as f64 / done.max(1) as f64;
                eprintln!(
                    "[{elapsed:7.1} s] {:5.1} % done, ETA {eta:6.0} s — {msg}, {} regions, {} backward stages in {:.1} s",
                    100.0 * done as f64 / self.total.max(1) as f64,
                    result.regions.len(),
                    result.stats.backward_stages,
                    result.stats.wall_s
                );
            }
        }
    }
    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}

/// The region results of `campaign` that the cache holds.
fn read_cache(campaign: &Campaign, dir: &Path) -> anyhow::Result<Vec<RegionResult>> {
    let mut out = Vec::new();
    for &mode in campaign.modes() {
        for (&(s, e), &trace) in &campaign.regions_needed() {
            let key = campaign.region_key(mode, s, e, trace);
            let path = dir.join(format!("{key}.json"));
            if !path.is_file() {
                continue;
            }
            let text = shared::files::read_regular_file(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            let r: RegionResult = serde_json::from_str(&text)
                .with_context(|| format!("reading {}", path.display()))?;
            anyhow::ensure!(
                r.key == key,
                "{}: holds the result of key {}",
                path.display(),
                r.key
            );
            out.push(r);
        }
    }
    Ok(out)
}

/// Adds a job's region results to the cache (written to a temporary name, then renamed, so a
/// reader never sees half a file).
fn write_cache(dir: &Path, result: &JobResult) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for r in &result.regions {
        let path = dir.join(format!("{}.json", r.key));
        let tmp = dir.join(format!("{}.json.{}", r.key, std::process::id()));
        std::fs::write(&tmp, serde_json::to_vec(r)?)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::makespan;

    #[test]
    fn the_makespan_is_the_last_worker_to_finish_taking_jobs_in_order() {
        assert_eq!(makespan(&[5.0, 3.0, 3.0, 1.0], 1), 12.0);
        assert_eq!(makespan(&[5.0, 3.0, 3.0, 1.0], 2), 6.0);
        // The largest job bounds it however many workers there are.
        assert_eq!(makespan(&[9.0, 1.0, 1.0], 8), 9.0);
        assert_eq!(makespan(&[], 4), 0.0);
    }
}
