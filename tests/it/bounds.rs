//! Every resource a request or a worker can consume has a bound (issue 25), shown against real
//! `phevlab serve` processes on loopback: slow heads and bodies are cut off while `/healthz`
//! answers; more idle sockets than the coordinator has descriptors lock nobody out; planning
//! bombs are refused or stopped within the planning budget, and stopped when the submitter goes
//! away; the work count follows CPU across control grids; a job too large for memory is refused
//! at planning, or by a worker with its reason; a panicking job fails, never its worker; a
//! lying worker's completions are refused and nothing is stored; 15 MiB strings are stored
//! truncated; open mode answers no other site; workers outlast 90 s of server errors; and every
//! command-line reader refuses `/dev/zero` and FIFOs at once.

use std::io::{Read as _, Write as _};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use shared::protocol::queue::{CampaignState, ClaimRequest, CompleteRequest, LeasedJob};
use worker::client::Client;

use crate::service::{bin, raw, rt, serve_with, wait_for, work, Proc};
use crate::support::{repo_root, temp_dir};

const USER: &str = "bounds-user-5d1e";
const WORKER: &str = "bounds-worker-77aa";

/// `phevlab serve` with both tokens under a shell's `limits` (`ulimit -n 256`, ...).
fn serve_limited(db: &Path, limits: &str, extra: &[&str]) -> (Proc, String) {
    let mut c = Command::new("bash");
    c.current_dir(repo_root())
        .env("RUST_LOG", "warn")
        .args(["-c", &format!("{limits} && exec \"$0\" serve \"$@\"")])
        .arg(env!("CARGO_BIN_EXE_phevlab"));
    serve_with(
        c,
        db,
        "127.0.0.1:0",
        extra,
        &[
            ("PHEVLAB_SUBMIT_TOKEN", USER),
            ("PHEVLAB_WORKER_TOKEN", WORKER),
        ],
    )
}

fn addr(url: &str) -> String {
    url.trim_start_matches("http://").to_owned()
}

/// Resident memory of a process, MiB.
fn rss_mib(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}

/// User + system CPU of a process so far, s.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

/// `GET /healthz` on a fresh connection: its time, or a panic naming what failed.
fn healthz_s(url: &str) -> f64 {
    let started = Instant::now();
    let mut s = TcpStream::connect(addr(url)).expect("connect for /healthz");
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        .unwrap();
    let mut answer = String::new();
    let _ = s.read_to_string(&mut answer);
    assert!(
        answer.starts_with("HTTP/1.1 200"),
        "/healthz answered {answer:?}"
    );
    started.elapsed().as_secs_f64()
}

/// Reads what the server sends until it closes (or `limit` passes): (answer, seconds).
fn read_until_closed(s: &mut TcpStream, limit: Duration) -> (String, f64) {
    let started = Instant::now();
    s.set_read_timeout(Some(limit)).unwrap();
    let mut answer = Vec::new();
    let _ = s.read_to_end(&mut answer);
    (
        String::from_utf8_lossy(&answer).into_owned(),
        started.elapsed().as_secs_f64(),
    )
}

#[test]
fn slow_heads_and_bodies_are_cut_off_while_healthz_answers() {
    let tmp = temp_dir("bounds-slow");
    let (server, url) = serve_limited(&tmp.path().join("q.sqlite"), "true", &[]);
    let pid = server.0.id();
    // Heads that never end, one byte a second, on 50 connections.
    let mut heads: Vec<TcpStream> = (0..50)
        .map(|_| {
            let mut s = TcpStream::connect(addr(&url)).unwrap();
            s.write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
                .unwrap();
            s
        })
        .collect();
    // A body that never ends: 100 kB declared, a byte a second.
    let mut body = TcpStream::connect(addr(&url)).unwrap();
    body.write_all(
        format!(
            "POST /v1/campaigns HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {USER}\r\n\
             Content-Type: application/yaml\r\nContent-Length: 100000\r\n\r\nname: x\n"
        )
        .as_bytes(),
    )
    .unwrap();
    let started = Instant::now();
    let mut slowest_health = 0.0f64;
    while started.elapsed() < Duration::from_secs(6) {
        for s in heads.iter_mut() {
            let _ = s.write_all(b"a");
        }
        let _ = body.write_all(b"#");
        slowest_health = slowest_health.max(healthz_s(&url));
        std::thread::sleep(Duration::from_secs(1));
    }
    // The heads are closed by the 10 s head timeout, the body answered 408 by the body bounds.
    let (answer, _) = read_until_closed(&mut body, Duration::from_secs(20));
    let body_s = started.elapsed().as_secs_f64();
    assert!(answer.starts_with("HTTP/1.1 408"), "slow body: {answer:?}");
    assert!(answer.contains("stopped arriving"), "{answer}");
    let mut closed = 0;
    for s in heads.iter_mut() {
        let (_, _) = read_until_closed(s, Duration::from_secs(15));
        closed += 1;
    }
    let heads_s = started.elapsed().as_secs_f64();
    println!(
        "slow heads: 50 closed by {heads_s:.1} s; slow body: 408 at {body_s:.1} s; /healthz \
         meanwhile at most {slowest_health:.3} s; server RSS {:.0} MiB",
        rss_mib(pid)
    );
    assert_eq!(closed, 50);
    assert!(heads_s < 25.0, "{heads_s}");
    assert!(slowest_health < 1.0, "{slowest_health}");
    healthz_s(&url);
}

#[test]
fn more_idle_sockets_than_descriptors_lock_nobody_out() {
    let tmp = temp_dir("bounds-fds");
    // 256 descriptors: about 128 client connections after the reserve.
    let (server, url) = serve_limited(&tmp.path().join("q.sqlite"), "ulimit -n 256", &[]);
    let pid = server.0.id();
    let mut idle = Vec::new();
    for _ in 0..400 {
        match TcpStream::connect(addr(&url)) {
            Ok(s) => idle.push(s),
            Err(e) => panic!("the kernel refused a connection: {e}"),
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    let mut slowest = 0.0f64;
    for _ in 0..20 {
        slowest = slowest.max(healthz_s(&url));
    }
    // A real request with a token gets through too.
    let rt = rt();
    let (s, b) = raw(
        &rt,
        reqwest::Method::GET,
        &format!("{url}/v1/campaigns"),
        Some(USER),
        "application/json",
        String::new(),
    );
    assert_eq!(s, 200, "{b}");
    let metrics = raw(
        &rt,
        reqwest::Method::GET,
        &format!("{url}/metrics"),
        None,
        "text/plain",
        String::new(),
    )
    .1;
    let metrics = metrics.as_str().unwrap_or("").to_owned();
    let counter = |name: &str| {
        metrics
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().last())
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0)
    };
    println!(
        "400 idle sockets against `ulimit -n 256`: /healthz at most {slowest:.3} s over 20 \
         calls; {} idle connections closed for newcomers, {} open; server RSS {:.0} MiB",
        counter("phevlab_connections_evicted_total"),
        counter("phevlab_connections_open"),
        rss_mib(pid)
    );
    assert!(slowest < 2.0, "{slowest}");
    assert!(
        counter("phevlab_connections_evicted_total") > 0,
        "{metrics}"
    );
    assert!(counter("phevlab_connections_open") <= 256, "{metrics}");
    drop(idle);
}

/// A route of `segments` speed-limit segments over `length_m`, as the week manifests name them.
fn route_yaml(segments: usize, length_m: f64) -> String {
    let mut y = format!("name: bomb\nlength_m: {length_m}\nspeed_limits:\n");
    for i in 0..segments {
        let start = i as f64 * length_m / segments as f64;
        let kmh = if i % 2 == 0 { 50 } else { 60 };
        y.push_str(&format!("  - {{from_m: {start:.3}, limit_kmh: {kmh}}}\n"));
    }
    y
}

/// A bundle: a week listing `route` `trips` times (home ↔ work), and `charging`.
fn week_bundle(route: &str, trips: usize, charging: &str, grid: &str) -> String {
    let mut week =
        String::from("name: bomb week\ndays:\n  - name: Monday\n    weekend: false\n    trips:\n");
    for t in 0..trips {
        let (to, kind) = if t % 2 == 0 {
            ("work", "work")
        } else {
            ("home", "home")
        };
        week.push_str(&format!(
            "      - {{label: T{t}, route: r.yaml, to: {to}, to_kind: {kind}}}\n"
        ));
    }
    let spec = format!(
        "name: bomb\nweek: {{routes: week.yaml}}\ncharging: {charging}\n{grid}\
         modes: [grouped]\noutputs: {{figures: false, sample: false}}\n"
    );
    serde_json::json!({
        "spec": spec,
        "source": "bomb.yaml",
        "files": {"week.yaml": week, "r.yaml": route},
    })
    .to_string()
}

fn post_bundle(rt: &tokio::runtime::Runtime, url: &str, body: String) -> (u16, serde_json::Value) {
    raw(
        rt,
        reqwest::Method::POST,
        &format!("{url}/v1/campaigns"),
        Some(USER),
        shared::protocol::queue::BUNDLE_MEDIA_TYPE,
        body,
    )
}

#[test]
fn planning_bombs_are_refused_within_the_budget_and_stop_when_the_submitter_goes() {
    let tmp = temp_dir("bounds-bombs");
    let (server, url) = serve_limited(
        &tmp.path().join("q.sqlite"),
        "ulimit -v 2000000",
        &["--max-plan-s", "1"],
    );
    let pid = server.0.id();
    let rt = rt();
    // The bomb: one 45,000-segment route listed 27,000 times.
    let big_route = route_yaml(45_000, 450_000.0);
    let body = week_bundle(
        &big_route,
        27_000,
        "{seed: 1, extended: {frequencies: [1, 2], variations: 2}}",
        "",
    );
    let mib = body.len() as f64 / (1 << 20) as f64;
    let started = Instant::now();
    let (s, b) = post_bundle(&rt, &url, body);
    let trips_s = started.elapsed().as_secs_f64();
    assert_eq!(s, 422, "{b}");
    assert!(b["detail"].as_str().unwrap_or("").contains("trips"), "{b}");
    // The same body again: the refusal is remembered.
    // Within the trip limit, the segments the trips bring are counted before the week holds them.
    let started = Instant::now();
    let (s, b) = post_bundle(
        &rt,
        &url,
        week_bundle(
            &big_route,
            1_000,
            "{seed: 1, extended: {frequencies: [1, 2], variations: 2}}",
            "",
        ),
    );
    let points_s = started.elapsed().as_secs_f64();
    assert_eq!(s, 422, "{b}");
    assert!(
        b["detail"].as_str().unwrap_or("").contains("segments"),
        "{b}"
    );
    // Within every size limit, but long to plan (about 2.5 s here): stopped by the 1 s budget.
    let route = route_yaml(40, 4_000.0);
    let coarse = "grid: {ds_m: 20, soc: {min_percent: 20, max_percent: 90, step_percent: 5}, speed: {min_mps: 0, max_mps: 30, step_mps: 3}, accel: {min_mps2: -3, max_mps2: 2.4, step_mps2: 0.6}, engine_power: {max_kw: 133, points: 4}}\n";
    let heavy = week_bundle(
        &route,
        2_000,
        "{seed: 1, extended: {frequencies: [1, 3], variations: 50000}}",
        coarse,
    );
    let started = Instant::now();
    let (s, b) = post_bundle(&rt, &url, heavy.clone());
    let budget_s = started.elapsed().as_secs_f64();
    assert_eq!(s, 422, "{b}");
    let detail = b["detail"].as_str().unwrap_or("").to_owned();
    assert!(detail.contains("--max-plan-s"), "{b}");
    assert!(budget_s < 4.0, "{budget_s}");
    // The same body is answered from the remembered refusal.
    let started = Instant::now();
    let (s, _) = post_bundle(&rt, &url, heavy);
    let again_s = started.elapsed().as_secs_f64();
    assert_eq!(s, 422);
    assert!(again_s < 1.0, "{again_s}");
    let rss_after = rss_mib(pid);
    healthz_s(&url);
    // A submitter that goes away, on a coordinator with a minute to plan: planning stops (its
    // CPU stops moving) though the plan alone would take seconds more.
    let (patient, patient_url) = serve_limited(
        &tmp.path().join("q2.sqlite"),
        "ulimit -v 2000000",
        &["--max-plan-s", "60"],
    );
    let patient_pid = patient.0.id();
    let other = week_bundle(
        &route,
        2_000,
        "{seed: 2, extended: {frequencies: [1, 2], variations: 66000}}",
        coarse,
    );
    let mut s = TcpStream::connect(addr(&patient_url)).unwrap();
    s.write_all(
        format!(
            "POST /v1/campaigns HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {USER}\r\n\
             Content-Type: {}\r\nContent-Length: {}\r\n\r\n",
            shared::protocol::queue::BUNDLE_MEDIA_TYPE,
            other.len()
        )
        .as_bytes(),
    )
    .unwrap();
    s.write_all(other.as_bytes()).unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let cpu_planning = cpu_s(patient_pid);
    drop(s);
    std::thread::sleep(Duration::from_millis(500));
    let cpu_then = cpu_s(patient_pid);
    std::thread::sleep(Duration::from_secs(2));
    let cpu_after_gone = cpu_s(patient_pid) - cpu_then;
    println!(
        "planning bombs: {mib:.1} MiB of 27,000 trips refused in {trips_s:.2} s; 1,000 trips of \
         45,000 segments in {points_s:.2} s; a plan within the limits stopped by the 1 s budget \
         in {budget_s:.2} s ({detail}); again in {again_s:.3} s; server RSS {rss_after:.0} MiB \
         under ulimit -v 2 GB. A submitter that left after 0.8 s ({cpu_planning:.2} CPU-s of \
         planning by then): {cpu_after_gone:.2} CPU-s in the 2 s after",
    );
    assert!(
        cpu_planning > 0.3,
        "planning had not started when the client left: {cpu_planning}"
    );
    assert!(
        cpu_after_gone < 0.3,
        "planning went on after the client left: {cpu_after_gone}"
    );
    healthz_s(&patient_url);
}

/// A one-day campaign on a grid of `soc_step` %, `speed_step` m/s, `accel_step` m/s² and
/// `powers` engine powers.
fn grid_campaign(
    name: &str,
    soc_step: f64,
    speed_step: f64,
    accel_step: f64,
    powers: u32,
) -> String {
    format!(
        "name: {name}\nvehicle: builtin\ngrid:\n  ds_m: 20\n  soc: {{min_percent: 20, max_percent: 90, step_percent: {soc_step}}}\n  \
         speed: {{min_mps: 0, max_mps: 30, step_mps: {speed_step}}}\n  accel: {{min_mps2: -3, max_mps2: 2.4, step_mps2: {accel_step}}}\n  \
         engine_power: {{max_kw: 133, points: {powers}}}\ngamma: 0.3\nsoc_full_percent: 70\nsoc_terminal_percent: 26\n\
         week: {{routes: representative, days: 1}}\ncharging: {{seed: 1, extended: {{frequencies: [1, 1], variations: 1}}}}\n\
         modes: [grouped]\noutputs: {{figures: false, sample: false}}\n"
    )
}

/// `phevlab run --dry-run`'s kernel evaluations, and the stage-states the old count gave.
fn counts_of(spec: &Path) -> (f64, f64) {
    let out = bin()
        .args(["run", "--dry-run", "--in-process"])
        .arg(spec)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    let evaluations: f64 = err
        .split("budgets: ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no budgets line in {err}"));
    let number_before = |marker: &str| -> f64 {
        let head = err.split(marker).next().unwrap_or("");
        head.rsplit(' ')
            .next()
            .unwrap_or("0")
            .parse()
            .unwrap_or(0.0)
    };
    let backward = number_before(" backward stages (a plain");
    let forward = number_before(" forward stages (plain");
    (evaluations, backward + forward)
}

/// CPU seconds of `phevlab run --in-process --threads 1` on `spec`.
fn cpu_of_run(spec: &Path, out: &Path) -> f64 {
    let script = format!(
        "TIMEFORMAT='%3U %3S'; time \"$0\" run --in-process --threads 1 --workers 1 --out {} {} >/dev/null 2>/dev/null",
        out.display(),
        spec.display()
    );
    let o = Command::new("bash")
        .args(["-c", &script])
        .arg(env!("CARGO_BIN_EXE_phevlab"))
        .current_dir(repo_root())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stderr);
    let last = text.lines().last().unwrap_or("");
    let parts: Vec<f64> = last
        .split_whitespace()
        .filter_map(|v| v.parse().ok())
        .collect();
    assert!(o.status.success() && parts.len() == 2, "{text}");
    parts[0] + parts[1]
}

#[test]
fn the_work_count_follows_cpu_across_control_grids_where_nodes_alone_did_not() {
    let tmp = temp_dir("bounds-work");
    let dir = tmp.path();
    // Equal SoC × speed nodes, 12 against 580 controls.
    let few = dir.join("few.yaml");
    let many = dir.join("many.yaml");
    std::fs::write(&few, grid_campaign("few", 1.25, 1.0, 0.6, 1)).unwrap();
    std::fs::write(&many, grid_campaign("many", 1.25, 1.0, 0.2, 20)).unwrap();
    let (few_eval, few_states) = counts_of(&few);
    let (many_eval, many_states) = counts_of(&many);
    let few_cpu = cpu_of_run(&few, &dir.join("few-out"));
    let many_cpu = cpu_of_run(&many, &dir.join("many-out"));
    // CPU per unit of each count; the ratio between the grids is what must stay near 1.
    let new_ratio = (many_cpu / many_eval) / (few_cpu / few_eval);
    let old_ratio = (many_cpu / many_states) / (few_cpu / few_states);
    println!(
        "work count vs CPU: few controls {few_eval:.3e} evaluations, {few_cpu:.2} CPU-s; many \
         {many_eval:.3e}, {many_cpu:.2} CPU-s; CPU per evaluation differs {new_ratio:.2}× \
         between them, CPU per stage (the old count's unit, equal nodes) {old_ratio:.2}×"
    );
    assert!(
        (0.33..3.0).contains(&new_ratio),
        "CPU per evaluation differs {new_ratio}× between the grids"
    );
    assert!(
        old_ratio > 3.0,
        "the grids were meant to differ in CPU per stage: {old_ratio}"
    );
}

#[test]
fn a_job_too_large_for_memory_is_refused_at_planning_naming_the_grid_and_the_budget() {
    let tmp = temp_dir("bounds-memory");
    let (_server, url) = serve_limited(
        &tmp.path().join("q.sqlite"),
        "true",
        &["--max-job-mib", "512"],
    );
    let rt = rt();
    let spec = grid_campaign("memory-bomb", 0.05, 0.5, 0.2, 20);
    let started = Instant::now();
    let (s, b) = raw(
        &rt,
        reqwest::Method::POST,
        &format!("{url}/v1/campaigns"),
        Some(USER),
        "application/yaml",
        spec,
    );
    let took = started.elapsed().as_secs_f64();
    println!("memory bomb: {s} in {took:.2} s: {}", b["detail"]);
    assert_eq!(s, 422, "{b}");
    assert_eq!(b["field"], "grid", "{b}");
    let detail = b["detail"].as_str().unwrap_or("");
    assert!(
        detail.contains("MiB") && detail.contains("--max-job-mib") && detail.contains("grid.soc"),
        "{detail}"
    );
    // The grid (ds 2 m, SoC every 0.05 %, speed every 0.1 m/s) under the defaults.
    let (_server2, url2) = serve_limited(&tmp.path().join("q2.sqlite"), "true", &[]);
    let spec = grid_campaign("issue-bomb", 0.05, 0.1, 0.2, 20).replace("ds_m: 20", "ds_m: 2");
    let (s, b) = raw(
        &rt,
        reqwest::Method::POST,
        &format!("{url2}/v1/campaigns"),
        Some(USER),
        "application/yaml",
        spec,
    );
    println!("the issue's grid under the defaults: {s}: {}", b["detail"]);
    assert_eq!(s, 422, "{b}");
    assert_eq!(b["field"], "grid", "{b}");
}

#[test]
fn a_panicking_job_and_a_job_too_big_for_its_workers_fail_with_their_reason_and_the_workers_go_on()
{
    let tmp = temp_dir("bounds-panic");
    let dir = tmp.path();
    // Attempts enough that only the same-failure rule can end a job within the test: a worker
    // may take back a job it refused, but the other one gets it within the back-off.
    let (_server, url) = serve_limited(
        &dir.join("q.sqlite"),
        "true",
        &["--test-jobs", "--max-attempts", "20", "--backoff-s", "0.2"],
    );
    let rt = rt();
    let client = Client::new(&url, Some(USER.into())).unwrap();
    let mut w1 = work(
        &url,
        &["--token", WORKER, "--threads", "1", "--max-job-mib", "16"],
    );
    let mut w2 = work(
        &url,
        &["--token", WORKER, "--threads", "1", "--max-job-mib", "16"],
    );
    let created = rt
        .block_on(client.submit("trivial: {name: p, jobs: 6, work_ms: 20, panic: [2]}\n"))
        .unwrap();
    let st = wait_for(
        &rt,
        &client,
        created.id,
        "panic campaign",
        Duration::from_secs(60),
        |s| s.jobs.queued + s.jobs.running == 0,
    );
    assert_eq!((st.jobs.done, st.jobs.failed), (5, 1), "{st:?}");
    let panicked = st.failures[0].error.clone();
    assert!(
        panicked.contains("panicked") && panicked.contains("same way on 2 workers"),
        "{panicked}"
    );
    // A campaign job whose estimate is over both workers' 16 MiB.
    let spec = grid_campaign("too-big", 2.5, 2.0, 0.6, 10);
    let created = rt.block_on(client.submit(&spec)).unwrap();
    let st = wait_for(
        &rt,
        &client,
        created.id,
        "too-big campaign",
        Duration::from_secs(120),
        |s| s.jobs.queued + s.jobs.running == 0,
    );
    assert!(st.jobs.failed >= 1 && st.jobs.done == 0, "{st:?}");
    let error = &st.failures[0].error;
    assert!(
        error.contains("MiB, budget 16 MiB") && error.contains("same way on 2 workers"),
        "{error}"
    );
    println!("panicking job: {panicked}\nmemory bomb job: {error}");
    // Both workers still run, and take the next campaign.
    assert!(w1.0.try_wait().unwrap().is_none() && w2.0.try_wait().unwrap().is_none());
    let created = rt
        .block_on(client.submit("trivial: {name: after, jobs: 4, work_ms: 10}\n"))
        .unwrap();
    let st = wait_for(
        &rt,
        &client,
        created.id,
        "after",
        Duration::from_secs(60),
        |s| s.state == CampaignState::Done,
    );
    assert_eq!(st.jobs.done, 4);
}

#[test]
fn a_panicking_job_on_the_embedded_runners_shared_pool_leaves_the_pool_and_worker_running() {
    // `phevlab run`'s shape: the coordinator and its local workers in one process, the workers
    // on one rayon pool.
    let tmp = temp_dir("bounds-embedded-panic");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut config =
            coordinator::Config::new(tmp.path().join("q.sqlite"), "127.0.0.1:0".parse().unwrap());
        config.limits.test_jobs = true;
        let running = coordinator::start(config, std::future::pending())
            .await
            .unwrap();
        let url = format!("http://{}", running.addr);
        let pool = std::sync::Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .unwrap(),
        );
        let (_stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        for i in 0..2 {
            let mut w = worker::WorkerConfig::new(&url);
            w.pool = Some(std::sync::Arc::clone(&pool));
            w.name = format!("embedded-{i}");
            w.claim_wait = Duration::from_millis(200);
            tokio::spawn(worker::run(w, stop_rx.clone()));
        }
        let client = Client::new(&url, None).unwrap();
        let created = client
            .submit("trivial: {name: p, jobs: 4, panic: [0, 3]}\n")
            .await
            .unwrap();
        let started = Instant::now();
        loop {
            let s = client.status(created.id).await.unwrap();
            if s.jobs.queued + s.jobs.running == 0 {
                assert_eq!((s.jobs.done, s.jobs.failed), (2, 2), "{s:?}");
                break;
            }
            assert!(started.elapsed() < Duration::from_secs(60), "{s:?}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let again = client
            .submit("trivial: {name: after, jobs: 3}\n")
            .await
            .unwrap();
        loop {
            let s = client.status(again.id).await.unwrap();
            if s.state == CampaignState::Done {
                break;
            }
            assert!(started.elapsed() < Duration::from_secs(90), "{s:?}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
}

fn claim(rt: &tokio::runtime::Runtime, url: &str, worker_name: &str) -> LeasedJob {
    let (s, b) = raw(
        rt,
        reqwest::Method::POST,
        &format!("{url}/v1/jobs/claim"),
        Some(WORKER),
        "application/json",
        serde_json::to_string(&ClaimRequest {
            worker: worker_name.into(),
            wait_ms: 10_000,
        })
        .unwrap(),
    );
    assert_eq!(s, 200, "{b}");
    serde_json::from_value(b).unwrap()
}

fn complete(
    rt: &tokio::runtime::Runtime,
    url: &str,
    job: &LeasedJob,
    result: serde_json::Value,
) -> (u16, serde_json::Value) {
    raw(
        rt,
        reqwest::Method::POST,
        &format!("{url}/v1/jobs/{}/complete", job.job_id),
        Some(WORKER),
        "application/json",
        serde_json::to_string(&CompleteRequest {
            lease_token: job.lease_token.clone(),
            result,
            duration_s: 0.5,
        })
        .unwrap(),
    )
}

#[test]
fn a_lying_workers_completions_are_refused_and_nothing_is_stored() {
    let tmp = temp_dir("bounds-liar");
    let (_server, url) = serve_limited(&tmp.path().join("q.sqlite"), "true", &[]);
    let rt = rt();
    let client = Client::new(&url, Some(USER.into())).unwrap();
    let spec = grid_campaign("liar", 5.0, 3.0, 0.6, 4);
    let created = rt.block_on(client.submit(&spec)).unwrap();
    assert_eq!(created.jobs.total(), 2, "{created:?}");
    let job = claim(&rt, &url, "liar");
    // The honest answer, computed here as a worker would.
    let campaign = shared::campaign::Campaign::from_yaml_str(&spec, "liar.yaml").unwrap();
    let job_spec: shared::campaign::JobSpec = serde_json::from_value(job.payload.clone()).unwrap();
    let honest =
        serde_json::to_value(shared::campaign::execute(&campaign, &job_spec).unwrap()).unwrap();
    let lie = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = honest.clone();
        f(&mut v);
        v
    };
    let lies: Vec<(&str, serde_json::Value)> = vec![
        (
            "SoC 5,500 %",
            lie(&|v| v["regions"][0]["soc_end"] = 55.0.into()),
        ),
        (
            "distance −1 m",
            lie(&|v| v["regions"][0]["distance_m"] = (-1.0).into()),
        ),
        (
            "fuel −1e300 g",
            lie(&|v| v["regions"][0]["fuel_g"] = (-1e300).into()),
        ),
        (
            "a leg's fuel −1",
            lie(&|v| v["regions"][0]["legs"][0]["fuel_g"] = (-1.0).into()),
        ),
        (
            "legs repeated 50×",
            lie(&|v| {
                let legs = v["regions"][0]["legs"].as_array().unwrap().clone();
                v["regions"][0]["legs"] =
                    legs.iter().cycle().take(legs.len() * 50).cloned().collect();
            }),
        ),
        (
            "a trace nobody asked for",
            lie(&|v| {
                v["regions"][0]["trace"] =
                    serde_json::json!([{"s_m": 0.0, "v_mps": 0.0, "soc": 0.7, "energy_j": 0.0}]);
            }),
        ),
        (
            "energy not fuel·LHV + battery",
            lie(&|v| {
                let e = v["regions"][0]["energy_j"].as_f64().unwrap();
                v["regions"][0]["energy_j"] = (e * 0.5 + 1.0).into();
            }),
        ),
        (
            "travel faster than the grid's top speed",
            lie(&|v| v["regions"][0]["travel_time_s"] = 1.0.into()),
        ),
        (
            "another job's key",
            lie(&|v| v["key"] = "0".repeat(64).into()),
        ),
        ("no regions", lie(&|v| v["regions"] = serde_json::json!([]))),
    ];
    for (what, result) in &lies {
        let (s, b) = complete(&rt, &url, &job, result.clone());
        assert_eq!(s, 400, "{what}: {b}");
        println!("lying worker, {what}: 400 {}", b["detail"]);
    }
    let st = rt.block_on(client.status(created.id)).unwrap();
    assert_eq!(st.jobs.done, 0, "nothing stored: {st:?}");
    let (s, b) = complete(&rt, &url, &job, honest);
    assert_eq!(s, 200, "{b}");
    let st = rt.block_on(client.status(created.id)).unwrap();
    assert_eq!(st.jobs.done, 1);
}

#[test]
fn fifteen_mib_strings_from_a_worker_are_stored_truncated_and_lists_stay_small() {
    let tmp = temp_dir("bounds-strings");
    let (server, url) = serve_limited(&tmp.path().join("q.sqlite"), "true", &["--test-jobs"]);
    let pid = server.0.id();
    let rt = rt();
    let client = Client::new(&url, Some(USER.into())).unwrap();
    let created = rt
        .block_on(client.submit("trivial: {name: s, jobs: 10}\n"))
        .unwrap();
    let huge = "x".repeat(15 << 20);
    for _ in 0..10 {
        let job = claim(&rt, &url, &huge);
        let (s, b) = raw(
            &rt,
            reqwest::Method::POST,
            &format!("{url}/v1/jobs/{}/fail", job.job_id),
            Some(WORKER),
            "application/json",
            serde_json::json!({"lease_token": job.lease_token, "error": huge, "disposition": "permanent"})
                .to_string(),
        );
        assert_eq!(s, 200, "{b}");
    }
    let status = rt
        .block_on(
            Client::new(&url, Some(USER.into()))
                .unwrap()
                .get_text(&format!("/v1/campaigns/{}", created.id)),
        )
        .unwrap();
    let list = rt
        .block_on(
            Client::new(&url, Some(USER.into()))
                .unwrap()
                .get_text("/v1/campaigns"),
        )
        .unwrap();
    let jobs = rt
        .block_on(
            Client::new(&url, Some(USER.into()))
                .unwrap()
                .get_text(&format!("/v1/campaigns/{}/jobs", created.id)),
        )
        .unwrap();
    println!(
        "ten 15 MiB errors and worker names: status {} kB, list {} kB, jobs page {} kB; server \
         RSS {:.0} MiB",
        status.len() / 1000,
        list.len() / 1000,
        jobs.len() / 1000,
        rss_mib(pid)
    );
    assert!(
        status.contains("truncated"),
        "{}",
        &status[..500.min(status.len())]
    );
    assert!(status.len() < 200_000, "{}", status.len());
    assert!(list.len() < 20_000, "{}", list.len());
    assert!(jobs.len() < 200_000, "{}", jobs.len());
}

#[test]
fn open_mode_answers_no_other_site_and_no_other_host_name() {
    let tmp = temp_dir("bounds-open");
    let mut c = bin();
    c.arg("serve");
    let (_server, url) = serve_with(c, &tmp.path().join("q.sqlite"), "127.0.0.1:0", &[], &[]);
    let port = url.rsplit(':').next().unwrap().to_owned();
    let send = |head: &str, body: &str| -> String {
        let mut s = TcpStream::connect(addr(&url)).unwrap();
        s.write_all(
            format!(
                "{head}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            )
            .as_bytes(),
        )
        .unwrap();
        read_until_closed(&mut s, Duration::from_secs(10)).0
    };
    let spec = "name: x\nweek: {routes: representative, days: 1}\ncharging: {seed: 1, extended: {frequencies: [1, 1], variations: 1}}\n";
    let cases = [
        (
            "text/plain from a page of another site",
            format!("POST /v1/campaigns HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://evil.example\r\nContent-Type: text/plain"),
            "Origin",
        ),
        (
            "text/plain without an Origin (a form)",
            format!("POST /v1/campaigns HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: text/plain"),
            "Content-Type",
        ),
        (
            "a rebound DNS name reading the list",
            "GET /v1/campaigns HTTP/1.1\r\nHost: attacker.example".to_owned(),
            "Host",
        ),
        (
            "a retry with no media type",
            format!("POST /v1/campaigns/1/retry HTTP/1.1\r\nHost: localhost:{port}"),
            "Content-Type",
        ),
    ];
    for (what, head, field) in &cases {
        let answer = send(head, spec);
        assert!(answer.starts_with("HTTP/1.1 403"), "{what}: {answer}");
        assert!(
            answer.contains(&format!("\"field\":\"{field}\"")),
            "{what}: {answer}"
        );
        println!("open mode, {what}: 403 naming {field}");
    }
    let answer = send(
        &format!("POST /v1/campaigns HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://127.0.0.1:{port}\r\nContent-Type: application/yaml"),
        spec,
    );
    assert!(answer.starts_with("HTTP/1.1 201"), "{answer}");
}

/// A proxy in front of `upstream` that answers every request with 503 until `until`, then
/// passes connections through.
fn flaky_proxy(upstream: String, until: Instant) -> String {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let at = listener.local_addr().unwrap().to_string();
    std::thread::spawn(move || {
        for client in listener.incoming() {
            let Ok(mut client) = client else { continue };
            let upstream = upstream.clone();
            std::thread::spawn(move || {
                if Instant::now() < until {
                    let mut buf = [0u8; 65536];
                    let _ = client.set_read_timeout(Some(Duration::from_secs(2)));
                    let _ = client.read(&mut buf);
                    let body = "{\"detail\":\"injected\",\"status\":503}";
                    let _ = client.write_all(
                        format!(
                            "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/problem+json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                            body.len()
                        )
                        .as_bytes(),
                    );
                    return;
                }
                let Ok(server) = TcpStream::connect(&upstream) else {
                    return;
                };
                let (mut c2, mut s2) = (client.try_clone().unwrap(), server.try_clone().unwrap());
                let up = std::thread::spawn(move || {
                    let _ = std::io::copy(&mut c2, &mut s2);
                    let _ = s2.shutdown(std::net::Shutdown::Write);
                });
                let (mut c3, mut s3) = (client, server);
                let _ = std::io::copy(&mut s3, &mut c3);
                let _ = c3.shutdown(std::net::Shutdown::Write);
                let _ = up.join();
            });
        }
    });
    format!("http://{at}")
}

#[test]
fn workers_outlast_ninety_seconds_of_server_errors() {
    let tmp = temp_dir("bounds-5xx");
    let (_server, url) = serve_limited(&tmp.path().join("q.sqlite"), "true", &["--test-jobs"]);
    let rt = rt();
    let client = Client::new(&url, Some(USER.into())).unwrap();
    let created = rt
        .block_on(client.submit("trivial: {name: outage, jobs: 3, work_ms: 10}\n"))
        .unwrap();
    let started = Instant::now();
    let proxy = flaky_proxy(addr(&url), started + Duration::from_secs(90));
    let mut w = Proc(
        bin()
            .args(["work", "--coordinator", &proxy, "--threads", "1"])
            .env("PHEVLAB_WORKER_TOKEN", WORKER)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let st = wait_for(
        &rt,
        &client,
        created.id,
        "outage campaign",
        Duration::from_secs(150),
        |s| s.state == CampaignState::Done,
    );
    let took = started.elapsed().as_secs_f64();
    println!("a worker behind 90 s of 503s: campaign done at {took:.0} s, worker still running");
    assert!(took >= 90.0, "{took}");
    assert_eq!(st.jobs.done, 3);
    assert!(w.0.try_wait().unwrap().is_none(), "the worker exited");
}

#[test]
fn every_command_line_reader_refuses_dev_zero_and_fifos_at_once() {
    let tmp = temp_dir("bounds-readers");
    let dir = tmp.path();
    let fifo = dir.join("pipe.csv");
    let made = Command::new("mkfifo").arg(&fifo).status();
    let have_fifo = made.is_ok_and(|s| s.success());
    std::os::unix::fs::symlink("/dev/zero", dir.join("zero.yaml")).unwrap();
    let zero_route = dir.join("zero.yaml").display().to_string();
    let route = repo_root()
        .join("campaigns/routes/route19.yaml")
        .display()
        .to_string();
    let mut cases: Vec<(String, Vec<String>)> = Vec::new();
    let targets: Vec<String> = if have_fifo {
        vec!["/dev/zero".into(), fifo.display().to_string()]
    } else {
        vec!["/dev/zero".into()]
    };
    for t in &targets {
        let v = |args: &[&str]| args.iter().map(|a| (*a).to_owned()).collect::<Vec<_>>();
        cases.push((
            format!("simulate --cycle {t}"),
            v(&["simulate", "--cycle", t, "--soc0", "0.9"]),
        ));
        cases.push((
            format!("solve --grid {t}"),
            v(&[
                "solve", "--route", &route, "--gamma", "0.4", "--soc0", "0.5", "--grid", t,
            ]),
        ));
        cases.push((
            format!("diagnose --calibrate {t}"),
            v(&["diagnose", "--calibrate", t]),
        ));
        cases.push((
            format!("simulate --plan {t}"),
            v(&["simulate", "--plan", t, "--route", &route, "--soc0", "0.5"]),
        ));
        cases.push((
            format!("solve --route {t}"),
            v(&["solve", "--route", t, "--gamma", "0.4", "--soc0", "0.5"]),
        ));
        cases.push((format!("run {t}"), v(&["run", t, "--dry-run"])));
    }
    cases.push((
        "solve --route zero.yaml → /dev/zero".into(),
        vec![
            "solve".into(),
            "--route".into(),
            zero_route,
            "--gamma".into(),
            "0.4".into(),
            "--soc0".into(),
            "0.5".into(),
        ],
    ));
    for (what, args) in &cases {
        let started = Instant::now();
        let mut child = bin()
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut waited = None;
        while started.elapsed() < Duration::from_secs(10) {
            if let Some(status) = child.try_wait().unwrap() {
                waited = Some(status);
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let Some(status) = waited else {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: still reading after 10 s");
        };
        let mut err = String::new();
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        assert!(!status.success(), "{what}: succeeded");
        assert!(
            err.contains("not a regular file") || err.contains("must end in"),
            "{what}: {err}"
        );
        println!(
            "{what}: refused in {:.3} s",
            started.elapsed().as_secs_f64()
        );
    }
}
