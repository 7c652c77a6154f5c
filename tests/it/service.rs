//! The campaign runner service with real processes on loopback: `phevlab serve` and `phevlab
//! work` started as child processes, driven over HTTP, killed with SIGKILL. Each test has its own
//! database in its own temporary folder. Trivial jobs (no physics) keep the fault tests fast; the
//! domain test compares three workers with the embedded run.

use std::io::{BufRead as _, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use shared::protocol::queue::{
    CampaignState, CampaignStatus, CompleteRequest, FailDisposition, LeaseOutcome, TrivialResult,
};
use worker::client::Client;

use crate::support::{repo_root, temp_dir};

/// A child process killed (SIGKILL) when dropped.
pub(crate) struct Proc(pub(crate) Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    pub(crate) fn sigkill(mut self) {
        self.0.kill().expect("SIGKILL");
        let _ = self.0.wait();
    }
}

pub(crate) fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_phevlab"));
    c.current_dir(repo_root()).env("RUST_LOG", "warn");
    c
}

/// Starts `phevlab serve` on `listen` and returns it with its URL (read from its first line).
pub(crate) fn serve(
    db: &Path,
    listen: &str,
    extra: &[&str],
    env: &[(&str, &str)],
) -> (Proc, String) {
    let mut with_tests = vec!["--test-jobs"];
    with_tests.extend_from_slice(extra);
    serve_as(db, listen, &with_tests, env)
}

/// `phevlab serve` with exactly these flags (`serve` adds `--test-jobs`).
pub(crate) fn serve_as(
    db: &Path,
    listen: &str,
    extra: &[&str],
    env: &[(&str, &str)],
) -> (Proc, String) {
    let mut c = bin();
    c.arg("serve");
    serve_with(c, db, listen, extra, env)
}

/// Starts `c` (`phevlab serve`, or a wrapper that execs it with `serve` as its first argument)
/// with the database, address and flags, and returns it with its URL (read from its first line).
pub(crate) fn serve_with(
    mut c: Command,
    db: &Path,
    listen: &str,
    extra: &[&str],
    env: &[(&str, &str)],
) -> (Proc, String) {
    c.arg("--db")
        .arg(db)
        .args(["--listen", listen])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    for (k, v) in env {
        c.env(k, v);
    }
    let mut child = c.spawn().expect("start phevlab serve");
    let stdout = child.stdout.take().expect("stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("read the listening line");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_owned();
    (Proc(child), url)
}

/// Starts `phevlab work` against `url`; a `--token T` among `extra` is passed as
/// `PHEVLAB_WORKER_TOKEN` (the command line refuses tokens: `ps` would show them).
pub(crate) fn work(url: &str, extra: &[&str]) -> Proc {
    let mut c = bin();
    c.args(["work", "--coordinator", url]);
    let mut args = extra.iter();
    while let Some(&a) = args.next() {
        if a == "--token" {
            c.env(
                "PHEVLAB_WORKER_TOKEN",
                args.next().expect("a token after --token"),
            );
        } else {
            c.arg(a);
        }
    }
    let child = c
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start phevlab work");
    Proc(child)
}

/// A loopback address with a port free now, for a coordinator restarted at the same URL.
pub(crate) fn free_listen() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    format!("127.0.0.1:{port}")
}

pub(crate) fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime")
}

/// Polls until `done(status)` or the deadline.
pub(crate) fn wait_for(
    rt: &tokio::runtime::Runtime,
    client: &Client,
    id: i64,
    what: &str,
    limit: Duration,
    done: impl Fn(&CampaignStatus) -> bool,
) -> CampaignStatus {
    let start = Instant::now();
    loop {
        if let Ok(s) = rt.block_on(client.status(id)) {
            if done(&s) {
                return s;
            }
            assert!(
                start.elapsed() < limit,
                "waited {limit:?} for {what}: {s:?}"
            );
        }
        assert!(start.elapsed() < limit, "waited {limit:?} for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Every index 0..n exactly once with value index², from `results.csv`.
fn check_trivial_results(rt: &tokio::runtime::Runtime, client: &Client, id: i64, n: u64) {
    let csv = rt
        .block_on(client.get_text(&format!("/v1/campaigns/{id}/results.csv")))
        .expect("results.csv");
    let mut seen = vec![0u32; n as usize];
    for line in csv.lines().skip(1) {
        let (i, v) = line.split_once(',').expect("two columns");
        let r = TrivialResult {
            index: i.parse().expect("index"),
            value: v.parse().expect("value"),
        };
        assert_eq!(r.value, r.index * r.index, "{line}");
        seen[r.index as usize] += 1;
    }
    let wrong: Vec<usize> = (0..seen.len()).filter(|&i| seen[i] != 1).collect();
    assert!(wrong.is_empty(), "indices missing or duplicated: {wrong:?}");
}

fn metric(rt: &tokio::runtime::Runtime, client: &Client, name: &str) -> f64 {
    let text = rt.block_on(client.get_text("/metrics")).expect("/metrics");
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
        .unwrap_or_else(|| panic!("no {name} in {text}"))
}

#[test]
fn a_worker_killed_mid_job_loses_its_lease_and_the_campaign_completes_once_each() {
    let tmp = temp_dir("svc-kill-worker");
    let dir = tmp.path();
    let (_server, url) = serve(
        &dir.join("q.sqlite"),
        "127.0.0.1:0",
        &["--lease-s", "1", "--backoff-s", "0"],
        &[],
    );
    let rt = rt();
    let client = Client::new(&url, None).unwrap();
    let n = 40;
    let created = rt
        .block_on(client.submit(&format!("trivial: {{name: kill, jobs: {n}, work_ms: 100}}")))
        .unwrap();
    let victim = work(&url, &[]);
    wait_for(
        &rt,
        &client,
        created.id,
        "the victim to hold a job",
        Duration::from_secs(20),
        |s| s.jobs.running == 1 && s.jobs.done >= 2,
    );
    victim.sigkill();
    let _w1 = work(&url, &[]);
    let _w2 = work(&url, &[]);
    let s = wait_for(
        &rt,
        &client,
        created.id,
        "completion",
        Duration::from_secs(60),
        |s| s.state != CampaignState::Running,
    );
    assert_eq!(s.state, CampaignState::Done, "{s:?}");
    assert_eq!(s.jobs.done, n);
    check_trivial_results(&rt, &client, created.id, n);
    assert!(metric(&rt, &client, "phevlab_lease_expiries_total") >= 1.0);
}

#[test]
fn a_coordinator_killed_mid_campaign_and_restarted_on_its_database_loses_nothing() {
    let tmp = temp_dir("svc-kill-coordinator");
    let dir = tmp.path();
    let db = dir.join("q.sqlite");
    // A fixed free port, so the workers find the restarted coordinator at the same URL.
    let listen = free_listen();
    let (server, url) = serve(&db, &listen, &["--lease-s", "2", "--backoff-s", "0"], &[]);
    let rt = rt();
    let client = Client::new(&url, None).unwrap();
    let n = 60;
    let created = rt
        .block_on(client.submit(&format!("trivial: {{name: crash, jobs: {n}, work_ms: 50}}")))
        .unwrap();
    let _w1 = work(&url, &[]);
    let _w2 = work(&url, &[]);
    let before = wait_for(
        &rt,
        &client,
        created.id,
        "some progress",
        Duration::from_secs(20),
        |s| s.jobs.done >= 10,
    );
    server.sigkill();
    std::thread::sleep(Duration::from_millis(300));
    let (_server, url2) = serve(&db, &listen, &["--lease-s", "2", "--backoff-s", "0"], &[]);
    assert_eq!(url, url2);
    let s = wait_for(
        &rt,
        &client,
        created.id,
        "completion after the restart",
        Duration::from_secs(60),
        |s| s.state != CampaignState::Running,
    );
    assert_eq!(s.state, CampaignState::Done, "{s:?}");
    assert!(s.jobs.done >= before.jobs.done);
    assert_eq!(s.jobs.done, n);
    // A trivial job's work is 1: progress by work equals progress by jobs here.
    assert_eq!((s.work.done, s.work.total), (n, n), "{s:?}");
    check_trivial_results(&rt, &client, created.id, n);
    // Posting the same spec again resumes it: nothing is queued twice.
    let again = rt
        .block_on(client.submit(&format!("trivial: {{name: crash, jobs: {n}, work_ms: 50}}")))
        .unwrap();
    assert!(again.resumed);
    assert_eq!(
        (again.id, again.jobs.done, again.jobs.queued),
        (created.id, n, 0)
    );
}

#[test]
fn a_late_completion_from_an_expired_lease_is_refused_and_a_repeat_is_a_no_op() {
    let tmp = temp_dir("svc-late");
    let dir = tmp.path();
    let (_server, url) = serve(
        &dir.join("q.sqlite"),
        "127.0.0.1:0",
        &["--lease-s", "0.3", "--backoff-s", "0"],
        &[],
    );
    let rt = rt();
    let client = Client::new(&url, None).unwrap();
    let created = rt
        .block_on(client.submit("trivial: {name: late, jobs: 1}"))
        .unwrap();
    let first = rt
        .block_on(client.claim("slow", Duration::from_secs(5)))
        .unwrap()
        .unwrap();
    std::thread::sleep(Duration::from_millis(900));
    let second = rt
        .block_on(client.claim("fast", Duration::from_secs(5)))
        .unwrap()
        .unwrap();
    assert_eq!((second.job_id, second.attempt), (first.job_id, 2));
    assert_ne!(first.lease_token, second.lease_token);
    let result = |token: &str, value: u64| CompleteRequest {
        lease_token: token.to_owned(),
        result: serde_json::json!({"index": 0, "value": value}),
        duration_s: 0.0,
    };
    let late = rt.block_on(client.complete(first.job_id, &result(&first.lease_token, 0)));
    assert_eq!(late.unwrap_err().status(), Some(409));
    let hb = rt.block_on(client.heartbeat(first.job_id, &first.lease_token, (None, None)));
    assert_eq!(hb.unwrap_err().status(), Some(409));
    let ok = rt
        .block_on(client.complete(second.job_id, &result(&second.lease_token, 0)))
        .unwrap();
    assert_eq!(ok, LeaseOutcome::Accepted);
    let again = rt
        .block_on(client.complete(second.job_id, &result(&second.lease_token, 0)))
        .unwrap();
    assert_eq!(again, LeaseOutcome::Duplicate);
    let late_again = rt.block_on(client.complete(first.job_id, &result(&first.lease_token, 0)));
    assert_eq!(late_again.unwrap_err().status(), Some(409));
    let s = rt.block_on(client.status(created.id)).unwrap();
    assert_eq!(s.state, CampaignState::Done);
    check_trivial_results(&rt, &client, created.id, 1);
}

/// Sends a raw request and returns (status, body).
pub(crate) fn raw(
    rt: &tokio::runtime::Runtime,
    method: reqwest::Method,
    url: &str,
    token: Option<&str>,
    content_type: &str,
    body: String,
) -> (u16, serde_json::Value) {
    rt.block_on(async {
        let mut r = reqwest::Client::new()
            .request(method, url)
            .header("content-type", content_type)
            .body(body);
        if let Some(t) = token {
            r = r.bearer_auth(t);
        }
        let response = r.send().await.expect("request");
        let status = response.status().as_u16();
        let text = response.text().await.unwrap_or_default();
        (
            status,
            serde_json::from_str(&text).unwrap_or(serde_json::Value::String(text)),
        )
    })
}

#[test]
fn every_bad_input_gets_its_status_and_the_server_stays_up() {
    let tmp = temp_dir("svc-bad-input");
    let dir = tmp.path();
    let (_server, url) = serve(
        &dir.join("q.sqlite"),
        "127.0.0.1:0",
        &["--max-body-bytes", "65536"],
        &[
            ("PHEVLAB_SUBMIT_TOKEN", "user-secret"),
            ("PHEVLAB_WORKER_TOKEN", "worker-secret"),
        ],
    );
    let rt = rt();
    let campaigns = format!("{url}/v1/campaigns");
    let user = Some("user-secret");
    let post = |token: Option<&str>, ct: &str, body: &str| {
        raw(
            &rt,
            reqwest::Method::POST,
            &campaigns,
            token,
            ct,
            body.to_owned(),
        )
    };
    let (s, b) = post(
        user,
        "application/yaml",
        "trivial:\n  name: [x\n  jobs: 2\n",
    );
    assert_eq!(s, 400, "{b}");
    assert!(
        b["line"].as_u64().is_some() && b["column"].as_u64().is_some(),
        "{b}"
    );
    let (s, b) = post(user, "application/json", "{\"trivial\": {\"name\": \"x\",");
    assert_eq!(s, 400, "{b}");
    assert!(b["line"].as_u64().is_some(), "{b}");
    let (s, b) = post(
        user,
        "application/yaml",
        "trivial: {name: x, jobs: 2, colour: red}\n",
    );
    assert_eq!(s, 422, "{b}");
    assert!(b["detail"].as_str().unwrap().contains("colour"), "{b}");
    let (s, b) = post(user, "application/yaml", "trivial: {name: x, jobs: 0}\n");
    assert_eq!(s, 422, "{b}");
    assert!(
        b["detail"].as_str().unwrap().contains("trivial.jobs")
            && b["detail"].as_str().unwrap().contains("1..=")
            && b["field"] == "trivial.jobs",
        "{b}"
    );
    let (s, _) = post(
        user,
        "application/yaml",
        &format!("trivial: {{name: {}, jobs: 1}}\n", "x".repeat(70_000)),
    );
    assert_eq!(s, 413);
    let (s, _) = post(None, "application/yaml", "trivial: {name: x, jobs: 1}\n");
    assert_eq!(s, 401);
    let (s, _) = post(
        Some("wrong"),
        "application/yaml",
        "trivial: {name: x, jobs: 1}\n",
    );
    assert_eq!(s, 403);
    let (s, _) = post(
        Some("worker-secret"),
        "application/yaml",
        "trivial: {name: x, jobs: 1}\n",
    );
    assert_eq!(s, 403, "the worker token may not submit");
    let (s, _) = raw(
        &rt,
        reqwest::Method::GET,
        &format!("{campaigns}/12345"),
        user,
        "text/plain",
        String::new(),
    );
    assert_eq!(s, 404);
    let (s, _) = raw(
        &rt,
        reqwest::Method::POST,
        &format!("{url}/v1/jobs/claim"),
        user,
        "application/json",
        "{\"worker\": \"w\"}".into(),
    );
    assert_eq!(s, 403, "the user token may not claim");
    // A job that cannot succeed fails with its reason; the rest completes.
    let (s, b) = post(
        user,
        "application/yaml",
        "trivial: {name: partial, jobs: 5, fail: [3]}\n",
    );
    assert_eq!(s, 201, "{b}");
    let id = b["id"].as_i64().unwrap();
    let _w = work(&url, &["--token", "worker-secret"]);
    let client = Client::new(&url, Some("user-secret".into())).unwrap();
    let st = wait_for(
        &rt,
        &client,
        id,
        "the partial campaign",
        Duration::from_secs(30),
        |s| s.state != CampaignState::Running && s.state != CampaignState::Queued,
    );
    assert_eq!(st.state, CampaignState::Failed, "{st:?}");
    assert_eq!((st.jobs.done, st.jobs.failed), (4, 1));
    assert!(
        st.failures[0].error.contains("configured to fail"),
        "{st:?}"
    );
    // An infeasible route inside a campaign: the jobs that drive it fail with the reason, the
    // rest completes.
    let source = repo_root().join("tests/it/fixtures/ev-campaign.yaml");
    let (_, bundle) = shared::campaign::Campaign::bundle_file(&source).unwrap();
    let ev = rt.block_on(client.submit_bundle(&bundle)).unwrap();
    let st = wait_for(
        &rt,
        &client,
        ev.id,
        "the EV campaign",
        Duration::from_secs(60),
        |s| s.state != CampaignState::Running && s.state != CampaignState::Queued,
    );
    assert_eq!(st.state, CampaignState::Failed, "{st:?}");
    assert!(st.jobs.done >= 1 && st.jobs.failed >= 1, "{st:?}");
    assert!(
        st.failures
            .iter()
            .all(|f| f.error.contains("infeasible") && f.error.contains("S2H1")),
        "{st:?}"
    );
    // Everything stored survived the bad requests, and the server still answers.
    let (s, b) = raw(
        &rt,
        reqwest::Method::GET,
        &format!("{url}/healthz"),
        None,
        "text/plain",
        String::new(),
    );
    assert_eq!((s, b), (200, serde_json::Value::String("ok\n".into())));
    let list = raw(
        &rt,
        reqwest::Method::GET,
        &campaigns,
        user,
        "text/plain",
        String::new(),
    )
    .1;
    assert_eq!(list.as_array().map(Vec::len), Some(2), "{list}");
}

#[test]
fn the_openapi_document_names_every_path() {
    let tmp = temp_dir("svc-openapi");
    let dir = tmp.path();
    let (_server, url) = serve(&dir.join("q.sqlite"), "127.0.0.1:0", &[], &[]);
    let rt = rt();
    let (s, doc) = raw(
        &rt,
        reqwest::Method::GET,
        &format!("{url}/v1/openapi.json"),
        None,
        "text/plain",
        String::new(),
    );
    assert_eq!(s, 200);
    for path in [
        "/v1/campaigns",
        "/v1/campaigns/{id}",
        "/v1/campaigns/{id}/retry",
        "/v1/campaigns/{id}/summary",
        "/v1/campaigns/{id}/variations/{n}",
        "/v1/campaigns/{id}/results.csv",
        "/v1/jobs/claim",
        "/v1/jobs/{id}/heartbeat",
        "/v1/jobs/{id}/complete",
        "/v1/jobs/{id}/fail",
        "/v1/campaigns/{id}/jobs",
        "/v1/campaigns/{id}/summary-so-far",
        "/v1/changes",
        "/v1/role",
        "/ui/",
        "/ui/campaigns/{id}",
        "/ui/assets/{name}",
        "/healthz",
        "/metrics",
    ] {
        assert!(doc["paths"].get(path).is_some(), "{path} missing");
    }
    // Without tokens, only loopback is accepted.
    let out = bin()
        .args(["serve", "--db"])
        .arg(dir.join("other.sqlite"))
        .args(["--listen", "0.0.0.0:0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("loopback"));
}

#[test]
fn the_queue_bench_completes_every_job_exactly_once_under_eight_concurrent_workers() {
    let out = crate::support::phevlab(&[
        "bench",
        "queue",
        "--jobs",
        "2000",
        "--workers",
        "8",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(report["completed"], 2000, "{report}");
    assert_eq!(report["exactly_once"], true, "{report}");
    assert!(report["claim_p99_ms"].as_f64().unwrap() >= report["claim_p50_ms"].as_f64().unwrap());
}

/// Every output file of a folder, by relative path.
pub(crate) fn files_under(root: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                if !rel.starts_with("queue.sqlite") {
                    out.push((rel, std::fs::read(&p).unwrap()));
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out.sort();
    out
}

#[test]
fn three_workers_give_the_embedded_runs_outputs_and_a_second_embedded_run_resumes() {
    let tmp = temp_dir("svc-three-workers");
    let dir = tmp.path();
    let campaign = repo_root().join("tests/it/fixtures/tiny-campaign.yaml");
    let embedded = dir.join("embedded");
    let run = |out: &Path| {
        bin()
            .args(["run"])
            .arg(&campaign)
            .args(["--workers", "2", "--out"])
            .arg(out)
            .output()
            .expect("phevlab run")
    };
    let first = run(&embedded);
    let first_err = String::from_utf8_lossy(&first.stderr);
    assert!(first.status.success(), "{first_err}");
    // The embedded run says where its dashboard is, and with which (read-only) token.
    assert!(
        first_err.contains("dashboard: http://127.0.0.1:")
            && first_err.contains("/ui/campaigns/1")
            && first_err.contains("read token: "),
        "{first_err}"
    );
    assert!(String::from_utf8_lossy(&first.stdout).contains("MPGe"));
    let expected = files_under(&embedded);
    assert!(
        expected.iter().any(|(n, _)| n == "summary.json"),
        "{:?}",
        expected.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    // Again on the same database: nothing is redone, the outputs are the same.
    let second = run(&embedded);
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(second.status.success(), "{stderr}");
    assert!(
        stderr.contains("resuming campaign 1") && stderr.contains("already done"),
        "{stderr}"
    );
    assert_eq!(files_under(&embedded), expected);

    let (_server, url) = serve(&dir.join("service.sqlite"), "127.0.0.1:0", &[], &[]);
    let workers: Vec<Proc> = (0..3).map(|_| work(&url, &[])).collect();
    let rt = rt();
    let client = Client::new(&url, None).unwrap();
    let (_, bundle) = shared::campaign::Campaign::bundle_file(&campaign).unwrap();
    let created = rt.block_on(client.submit_bundle(&bundle)).unwrap();
    let st = wait_for(
        &rt,
        &client,
        created.id,
        "the campaign",
        Duration::from_secs(120),
        |s| s.state != CampaignState::Running && s.state != CampaignState::Queued,
    );
    assert_eq!(st.state, CampaignState::Done, "{st:?}");
    // Progress counts work (backward-stage equivalents) as the in-process run does, all done.
    let planned: u64 = shared::campaign::Campaign::from_file(&campaign)
        .unwrap()
        .plan()
        .iter()
        .map(shared::campaign::JobSpec::work)
        .sum();
    assert_eq!((st.work.done, st.work.total), (planned, planned), "{st:?}");
    drop(workers);
    let names: Vec<String> = serde_json::from_str(
        &rt.block_on(client.get_text(&format!("/v1/campaigns/{}/files", created.id)))
            .unwrap(),
    )
    .unwrap();
    let mut served = Vec::new();
    for name in names {
        let bytes = rt
            .block_on(client.get_bytes(&format!("/v1/campaigns/{}/files/{name}", created.id)))
            .unwrap();
        served.push((name, bytes));
    }
    served.sort();
    assert_eq!(served.len(), expected.len());
    for ((n1, b1), (n2, b2)) in served.iter().zip(&expected) {
        assert_eq!(n1, n2);
        assert!(
            b1 == b2,
            "{n1} differs between three workers and the embedded run"
        );
    }
    let summary = rt.block_on(client.summary(created.id)).unwrap();
    assert_eq!(summary["campaign"], "tiny");
    // The dashboard's summary so far is the whole summary once the campaign is done.
    let so_far: serde_json::Value = serde_json::from_str(
        &rt.block_on(client.get_text(&format!("/v1/campaigns/{}/summary-so-far", created.id)))
            .unwrap(),
    )
    .unwrap();
    assert_eq!(so_far["complete"], true, "{so_far}");
    assert_eq!(so_far["pending"], serde_json::json!([]), "{so_far}");
    assert_eq!(so_far["cells"], summary["cells"]);
    let v = rt
        .block_on(client.get_text(&format!("/v1/campaigns/{}/variations/1", created.id)))
        .unwrap();
    assert!(v.contains("regions"), "{v}");
}

#[test]
fn sigterm_releases_the_running_job_and_cancel_and_retry_do_what_they_say() {
    let tmp = temp_dir("svc-sigterm");
    let dir = tmp.path();
    let (_server, url) = serve(
        &dir.join("q.sqlite"),
        "127.0.0.1:0",
        &["--backoff-s", "0"],
        &[],
    );
    let rt = rt();
    let client = Client::new(&url, None).unwrap();
    let slow = rt
        .block_on(client.submit("trivial: {name: slow, jobs: 1, work_ms: 20000}"))
        .unwrap();
    let w = work(&url, &["--grace-s", "0.2"]);
    wait_for(
        &rt,
        &client,
        slow.id,
        "the job to run",
        Duration::from_secs(20),
        |s| s.jobs.running == 1,
    );
    let pid = w.0.id().to_string();
    let term = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(term.success());
    let mut w = w;
    let exited = (0..100).any(|_| {
        std::thread::sleep(Duration::from_millis(50));
        matches!(w.0.try_wait(), Ok(Some(_)))
    });
    assert!(exited, "the worker did not exit on SIGTERM");
    // Released at once (no lease expiry), and the attempt was given back.
    let s = rt.block_on(client.status(slow.id)).unwrap();
    assert_eq!((s.jobs.queued, s.jobs.running), (1, 0), "{s:?}");
    let again = rt
        .block_on(client.claim("t", Duration::from_secs(1)))
        .unwrap()
        .unwrap();
    assert_eq!(again.attempt, 1);
    // Cancel: the lease stops being current, the campaign reads cancelled.
    let del = raw(
        &rt,
        reqwest::Method::DELETE,
        &format!("{url}/v1/campaigns/{}", slow.id),
        None,
        "text/plain",
        String::new(),
    );
    assert_eq!(del.0, 200);
    assert_eq!(del.1["state"], "cancelled", "{}", del.1);
    let late = CompleteRequest {
        lease_token: again.lease_token.clone(),
        result: serde_json::json!({"index": 0, "value": 0}),
        duration_s: 0.0,
    };
    assert_eq!(
        rt.block_on(client.complete(again.job_id, &late))
            .unwrap_err()
            .status(),
        Some(409)
    );
    // Retry re-queues only the failed jobs, and their error stays readable.
    let partial = rt
        .block_on(client.submit("trivial: {name: p, jobs: 3, fail: [1]}"))
        .unwrap();
    let _w = work(&url, &[]);
    let s = wait_for(
        &rt,
        &client,
        partial.id,
        "the partial campaign",
        Duration::from_secs(20),
        |s| s.state == CampaignState::Failed,
    );
    assert_eq!(s.failures.len(), 1);
    let retry = raw(
        &rt,
        reqwest::Method::POST,
        &format!("{url}/v1/campaigns/{}/retry", partial.id),
        None,
        // Open mode takes no POST a page of another site could send (text/plain is one).
        "application/json",
        String::new(),
    );
    assert_eq!(
        (retry.0, &retry.1["requeued"]),
        (200, &serde_json::json!(1))
    );
    let s = wait_for(
        &rt,
        &client,
        partial.id,
        "the retried job",
        Duration::from_secs(20),
        |s| s.state == CampaignState::Failed && s.failures[0].attempts == 2,
    );
    assert_eq!(s.jobs.done, 2);
    assert!(s.failures[0].error.contains("configured to fail"));
}

#[test]
fn two_slurm_array_tasks_run_the_quick_campaign_to_the_embedded_runs_outputs() {
    let have = |bin: &str| {
        Command::new("sh")
            .args(["-c", &format!("command -v {bin}")])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    if !(root && have("slurmctld") && have("munged") && have("curl")) {
        eprintln!("SKIP: single-node Slurm needs root, slurm-wlm, munge and curl (apt-get install slurm-wlm munge)");
        return;
    }
    let out = Command::new("bash")
        .arg(repo_root().join("deploy/slurm/e2e.sh"))
        .current_dir(repo_root())
        .env("PHEVLAB_BIN", env!("CARGO_BIN_EXE_phevlab"))
        .env("PHEVLAB_E2E_INSTALL", "0")
        .output()
        .expect("run e2e.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("PASS:"),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn heartbeats_keep_a_job_longer_than_its_lease() {
    let tmp = temp_dir("svc-heartbeat");
    let dir = tmp.path();
    let (_server, url) = serve(
        &dir.join("q.sqlite"),
        "127.0.0.1:0",
        &["--lease-s", "0.5"],
        &[],
    );
    let rt = rt();
    let client = Client::new(&url, None).unwrap();
    let c = rt
        .block_on(client.submit("trivial: {name: long, jobs: 1, work_ms: 2000}"))
        .unwrap();
    let _w = work(&url, &[]);
    let s = wait_for(
        &rt,
        &client,
        c.id,
        "the long job",
        Duration::from_secs(20),
        |s| s.state == CampaignState::Done,
    );
    assert!(s.job_time_s >= 2.0, "{s:?}");
    assert_eq!(metric(&rt, &client, "phevlab_lease_expiries_total"), 0.0);
    assert_eq!(metric(&rt, &client, "phevlab_claims_total"), 1.0);
}

/// The dashboard's side of the API: the read token reads (campaigns, jobs, the change counter,
/// its role) and changes nothing; jobs say which worker holds each lease and when it last beat,
/// and keep their error; the change counter moves with the queue; the page shells need no
/// token and carry the content security policy.
#[test]
fn the_read_token_watches_and_the_jobs_say_who_holds_what_and_why_it_failed() {
    let tmp = temp_dir("svc-dashboard-api");
    let (submit, worker_token, read) = ("s-t0ken", "w-t0ken", "r-t0ken");
    let (_server, url) = serve(
        &tmp.path().join("q.sqlite"),
        "127.0.0.1:0",
        &["--backoff-s", "0"],
        &[
            ("PHEVLAB_SUBMIT_TOKEN", submit),
            ("PHEVLAB_WORKER_TOKEN", worker_token),
            ("PHEVLAB_READ_TOKEN", read),
        ],
    );
    let rt = rt();
    let get = |path: &str, token: Option<&str>| {
        raw(
            &rt,
            reqwest::Method::GET,
            &format!("{url}{path}"),
            token,
            "text/plain",
            String::new(),
        )
    };
    let yaml = "application/yaml";
    let post = |path: &str, token: Option<&str>, body: &str| {
        raw(
            &rt,
            reqwest::Method::POST,
            &format!("{url}{path}"),
            token,
            yaml,
            body.to_owned(),
        )
    };
    // Roles.
    assert_eq!(get("/v1/role", Some(read)).1["role"], "read");
    assert_eq!(get("/v1/role", Some(submit)).1["role"], "submit");
    assert_eq!(get("/v1/role", Some(worker_token)).0, 403);
    assert_eq!(get("/v1/role", None).0, 401);
    let (status, body) = post("/v1/campaigns", Some(read), "trivial: {name: r, jobs: 1}\n");
    assert_eq!(status, 403, "{body}");
    assert_eq!(get("/v1/campaigns", Some(read)).1, serde_json::json!([]));
    // The change counter: at once without `after`; moved by a submission while a poll waits.
    let (status, changes) = get("/v1/changes", Some(read));
    assert_eq!(status, 200, "{changes}");
    let before = changes["version"].as_u64().unwrap();
    let idle = get(
        &format!("/v1/changes?after={before}&wait_ms=100"),
        Some(read),
    )
    .1;
    assert_eq!(
        idle["version"].as_u64(),
        Some(before),
        "nothing changed: the same number"
    );
    let waiter = {
        let url = url.clone();
        std::thread::spawn(move || {
            let rt = self::rt();
            raw(
                &rt,
                reqwest::Method::GET,
                &format!("{url}/v1/changes?after={before}&wait_ms=30000"),
                Some("r-t0ken"),
                "text/plain",
                String::new(),
            )
        })
    };
    std::thread::sleep(Duration::from_millis(200));
    let (status, created) = post(
        "/v1/campaigns",
        Some(submit),
        "trivial: {name: p, jobs: 3, fail: [1]}\n",
    );
    assert_eq!(status, 201, "{created}");
    let id = created["id"].as_i64().unwrap();
    let woken = waiter.join().unwrap().1;
    assert!(woken["version"].as_u64().unwrap() > before, "{woken}");
    let (status, problem) = get("/v1/changes?wait_ms=30001", Some(read));
    assert_eq!(
        (status, problem["field"].as_str()),
        (422, Some("wait_ms")),
        "{problem}"
    );
    // A lease taken by hand: its worker, claim and heartbeat times.
    let client = Client::new(&url, Some(worker_token.to_owned())).unwrap();
    let leased = rt
        .block_on(client.claim("by-hand", Duration::from_secs(5)))
        .unwrap()
        .unwrap();
    let running = get(
        &format!("/v1/campaigns/{id}/jobs?state=running"),
        Some(read),
    )
    .1;
    let job = &running["jobs"][0];
    assert_eq!(
        (running["total"].as_u64(), job["worker"].as_str()),
        (Some(1), Some("by-hand")),
        "{running}"
    );
    assert_eq!(job["claimed_ms"], job["heartbeat_ms"], "{job}");
    assert!(
        job["lease_expires_ms"].as_i64() > job["claimed_ms"].as_i64(),
        "{job}"
    );
    std::thread::sleep(Duration::from_millis(20));
    rt.block_on(client.heartbeat(leased.job_id, &leased.lease_token, (None, None)))
        .unwrap();
    let beat = get(
        &format!("/v1/campaigns/{id}/jobs?state=running"),
        Some(read),
    )
    .1;
    assert!(
        beat["jobs"][0]["heartbeat_ms"].as_i64() > job["claimed_ms"].as_i64(),
        "{beat}"
    );
    rt.block_on(client.fail(
        leased.job_id,
        &leased.lease_token,
        "released by the test",
        FailDisposition::Release,
    ))
    .unwrap();
    // A real worker runs them: one fails through the fail endpoint and keeps its error.
    let _worker = work(&url, &["--token", worker_token]);
    let reader = Client::new(&url, Some(read.to_owned())).unwrap();
    let st = wait_for(
        &rt,
        &reader,
        id,
        "the campaign to fail",
        Duration::from_secs(30),
        |s| s.state == CampaignState::Failed,
    );
    assert!(
        st.finished_ms.is_some_and(|f| f >= st.submitted_ms) && st.submitted_ms > 0,
        "{st:?}"
    );
    let failed = get(&format!("/v1/campaigns/{id}/jobs?state=failed"), Some(read)).1;
    let job = &failed["jobs"][0];
    assert_eq!(failed["total"], 1, "{failed}");
    assert!(
        job["error"]
            .as_str()
            .unwrap()
            .contains("configured to fail"),
        "{job}"
    );
    assert!(
        job["failed_ms"].as_i64().is_some() && job["worker"].is_string(),
        "{job}"
    );
    let done = get(
        &format!("/v1/campaigns/{id}/jobs?state=done&limit=1&offset=1"),
        Some(read),
    )
    .1;
    assert_eq!(
        (done["total"].as_u64(), done["offset"].as_u64()),
        (Some(2), Some(1)),
        "{done}"
    );
    assert_eq!(done["jobs"].as_array().map(Vec::len), Some(1), "{done}");
    assert!(
        done["jobs"][0]["done_ms"].is_i64() && done["jobs"][0]["duration_s"].is_f64(),
        "{done}"
    );
    let all = get(&format!("/v1/campaigns/{id}/jobs"), Some(read)).1;
    assert_eq!(all["total"], 3, "{all}");
    for (query, field) in [
        ("state=bogus", "state"),
        ("limit=0", "limit"),
        ("limit=1001", "limit"),
    ] {
        let (status, problem) = get(&format!("/v1/campaigns/{id}/jobs?{query}"), Some(read));
        assert_eq!(
            (status, problem["field"].as_str()),
            (422, Some(field)),
            "{query}: {problem}"
        );
    }
    assert_eq!(
        get(&format!("/v1/campaigns/{id}/jobs?limit=x"), Some(read)).0,
        400
    );
    assert_eq!(get("/v1/campaigns/999/jobs", Some(read)).0, 404);
    // Reading is all the read token does.
    assert_eq!(
        post(&format!("/v1/campaigns/{id}/retry"), Some(read), "").0,
        403
    );
    let del = raw(
        &rt,
        reqwest::Method::DELETE,
        &format!("{url}/v1/campaigns/{id}"),
        Some(read),
        "text/plain",
        String::new(),
    );
    assert_eq!(del.0, 403);
    assert_eq!(
        get(&format!("/v1/campaigns/{id}/summary-so-far"), Some(read)).1["cells"],
        serde_json::json!([])
    );
    assert_eq!(get(&format!("/v1/campaigns/{id}/spec"), Some(read)).0, 200);
    // The page shells: no token needed, no data in them, the policy on every one.
    let page = rt
        .block_on(reqwest::get(format!("{url}/ui/campaigns/{id}")))
        .unwrap();
    assert_eq!(page.status(), 200);
    let csp = page.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .to_owned();
    assert!(
        csp.contains("script-src 'self'") && !csp.contains("unsafe-inline"),
        "{csp}"
    );
    let html = rt.block_on(page.text()).unwrap();
    assert!(!html.contains("configured to fail") && html.contains("/ui/assets/app.js"));
    let js = rt
        .block_on(reqwest::get(format!("{url}/ui/assets/app.js")))
        .unwrap();
    assert!(js.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/javascript"));
    assert_eq!(get("/ui/assets/nope.js", None).0, 404);
    let root = rt
        .block_on(
            reqwest::Client::builder()
                .redirect(reqwest::redirect::Policy::none())
                .build()
                .unwrap()
                .get(format!("{url}/"))
                .send(),
        )
        .unwrap();
    assert_eq!(
        (
            root.status().as_u16(),
            root.headers()["location"].to_str().unwrap()
        ),
        (303, "/ui/")
    );
}
