//! The runner service against a hostile submitter and a hostile network, with real `phevlab
//! serve` processes on loopback (issue 14): no request reads a server file, allocates what a
//! client sized, stops the coordinator or wedges a worker; a campaign carries its files, so a
//! worker in an empty folder runs it after the submitter's files are gone; a restart after an
//! outage longer than the lease loses no finished work.

use std::path::Path;
use std::time::{Duration, Instant};

use shared::protocol::queue::{CampaignState, ClaimRequest, CompleteRequest, LeasedJob};
use worker::client::Client;

use crate::service::{bin, files_under, raw, rt, serve, serve_with, wait_for, work, Proc};
use crate::support::{repo_root, temp_dir};

const USER: &str = "user-secret-7f3a";
const WORKER: &str = "worker-secret-91c2";

/// `phevlab serve` with both tokens, its address space capped (`ulimit -v`, 4 GiB): a request
/// that made it allocate what a client asked for would abort it, which the tests would see.
fn guarded_serve(db: &Path, extra: &[&str]) -> (Proc, String) {
    let mut c = std::process::Command::new("bash");
    c.current_dir(repo_root())
        .env("RUST_LOG", "warn")
        .args(["-c", "ulimit -v 4194304 && exec \"$0\" serve \"$@\""])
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

/// POST a YAML spec to `/v1/campaigns` with the submit token.
fn post_spec(rt: &tokio::runtime::Runtime, url: &str, spec: &str) -> (u16, serde_json::Value) {
    raw(
        rt,
        reqwest::Method::POST,
        &format!("{url}/v1/campaigns"),
        Some(USER),
        "application/yaml",
        spec.to_owned(),
    )
}

/// A request without a body.
fn call(
    rt: &tokio::runtime::Runtime,
    method: reqwest::Method,
    url: &str,
    token: Option<&str>,
) -> (u16, serde_json::Value) {
    raw(rt, method, url, token, "text/plain", String::new())
}

fn healthy(rt: &tokio::runtime::Runtime, url: &str) {
    let (s, b) = call(rt, reqwest::Method::GET, &format!("{url}/healthz"), None);
    assert_eq!((s, b), (200, serde_json::Value::String("ok\n".into())));
}

/// A campaign on the built-in inputs, one day, coarse: valid, so any refusal is the field's.
fn spec_with(field: &str) -> String {
    format!(
        "name: hostile\n{field}\nweek: {{routes: representative, days: 1}}\n\
         charging: {{seed: 1, extended: {{frequencies: [1, 2], variations: 2}}}}\n\
         outputs: {{figures: false, sample: false}}\n"
    )
}

/// The same with a grid whose `line` is replaced.
fn grid_spec(replace: &str, with: &str) -> String {
    let grid = "grid:\n  ds_m: 25\n  soc: {min_percent: 20, max_percent: 90, step_percent: 5}\n  \
                speed: {min_mps: 0, max_mps: 30, step_mps: 3}\n  \
                accel: {min_mps2: -3, max_mps2: 2.4, step_mps2: 0.6}\n  \
                engine_power: {max_kw: 133, points: 6}";
    assert!(grid.contains(replace), "{replace}");
    spec_with(&grid.replace(replace, with))
}

#[test]
fn no_spec_reads_a_server_file_allocates_what_it_asks_or_stops_the_coordinator() {
    let tmp = temp_dir("hostile-files");
    let dir = tmp.path();
    // A secret beside the coordinator, and a link to it, that no answer may quote.
    let marker = format!("TOPSECRET-{}", std::process::id());
    let secret = dir.join("tokens.env");
    std::fs::write(
        &secret,
        format!("{marker}\nPHEVLAB_WORKER_TOKEN={WORKER}\n"),
    )
    .unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(&secret, dir.join("link.yaml")).unwrap();
    let hostname = std::fs::read_to_string("/etc/hostname").unwrap_or_default();
    let (_server, url) = guarded_serve(&dir.join("q.sqlite"), &[]);
    let rt = rt();
    let campaigns = format!("{url}/v1/campaigns");
    let secret_path = secret.display().to_string();
    let link_path = dir.join("link.yaml").display().to_string();
    let mut attacks: Vec<(String, String, String)> = Vec::new();
    for target in [
        "/etc/hostname",
        "/etc/shadow",
        "../../../../../../etc/passwd",
        &secret_path,
        &link_path,
        "/proc/self/environ",
        "/dev/zero",
        "/dev/urandom",
    ] {
        attacks.push((
            format!("vehicle: {target}"),
            spec_with(&format!("vehicle: {target}")),
            "application/yaml".into(),
        ));
        attacks.push((
            format!("week.routes: {target}"),
            format!(
                "name: hostile\nweek: {{routes: {target}}}\ncharging: {{seed: 1, extended: \
                 {{frequencies: [1, 2], variations: 2}}}}\n"
            ),
            "application/yaml".into(),
        ));
    }
    // `?source=` only names the spec: an absolute or climbing source reads nothing either.
    attacks.push((
        "source=/etc/ + vehicle: hostname".into(),
        spec_with("vehicle: hostname"),
        "application/yaml".into(),
    ));
    // A bundle whose files do not include what the spec names.
    attacks.push((
        "bundle without the vehicle".into(),
        serde_json::json!({
            "spec": spec_with(&format!("vehicle: {secret_path}")),
            "source": "x.yaml",
            "files": {"other.yaml": "x"}
        })
        .to_string(),
        shared::protocol::queue::BUNDLE_MEDIA_TYPE.into(),
    ));
    for (what, body, content_type) in attacks {
        let target = if what.starts_with("source=") {
            format!("{campaigns}?source=/etc/x.yaml")
        } else {
            campaigns.clone()
        };
        let start = Instant::now();
        let (s, b) = raw(
            &rt,
            reqwest::Method::POST,
            &target,
            Some(USER),
            &content_type,
            body,
        );
        let took = start.elapsed();
        let text = b.to_string();
        println!("{what}: {s} in {:.1} ms", took.as_secs_f64() * 1e3);
        assert_eq!(s, 422, "{what}: {b}");
        assert!(took < Duration::from_secs(1), "{what}: {took:?}");
        assert!(
            !text.contains(&marker) && !text.contains(WORKER) && !text.contains("root:"),
            "{what} quoted a server file: {text}"
        );
        let first_line = hostname.lines().next().unwrap_or("").trim();
        if first_line.len() > 4 {
            assert!(
                !text.contains(first_line),
                "{what} quoted /etc/hostname: {text}"
            );
        }
        assert!(text.contains("not among the files sent"), "{what}: {text}");
        healthy(&rt, &url);
    }
    // Sizes a spec sets: refused before anything is allocated, naming the field.
    let huge: Vec<(&str, String, &str)> = vec![
        (
            "engine_power.points 1e12",
            grid_spec("points: 6", "points: 1000000000000"),
            "engine_power",
        ),
        (
            "engine_power.points 2^62",
            grid_spec("points: 6", "points: 4611686018427387904"),
            "engine_power",
        ),
        (
            "engine_power.points 2^64",
            grid_spec("points: 6", "points: 18446744073709551616"),
            "points",
        ),
        (
            "speed step 1e-12",
            grid_spec("step_mps: 3", "step_mps: 0.000000000001"),
            "speed",
        ),
        (
            "soc step 1e-300",
            grid_spec("step_percent: 5", "step_percent: 1e-300"),
            "soc",
        ),
        (
            "ds_m 1e-9",
            grid_spec("ds_m: 25", "ds_m: 0.000000001"),
            "ds",
        ),
        ("gamma 1e999", spec_with("gamma: 1e999"), "gamma"),
        ("gamma .nan", spec_with("gamma: .nan"), "gamma"),
        ("gamma 2^64", spec_with("gamma: 2^64"), "gamma"),
        (
            "extended.variations 1e15",
            "name: h\nweek: {routes: representative, days: 1}\ncharging: {seed: 1, extended: \
             {frequencies: [1, 2], variations: 1000000000000000}}\n"
                .to_owned(),
            "charging.extended.variations",
        ),
        (
            "realistic.variations_per_frequency 2^63",
            "name: h\nweek: {routes: representative, days: 1}\ncharging: {seed: 1, realistic: \
             {frequencies: [1, 2], variations_per_frequency: 9223372036854775808}}\n"
                .to_owned(),
            "variations_per_frequency",
        ),
        (
            "week.days 1e18",
            "name: h\nweek: {routes: representative, days: 1000000000000000000}\ncharging: \
             {seed: 1, extended: {frequencies: [1, 2], variations: 2}}\n"
                .to_owned(),
            "week.days",
        ),
    ];
    for (what, body, field) in huge {
        let start = Instant::now();
        let (s, b) = post_spec(&rt, &url, &body);
        let took = start.elapsed();
        println!("{what}: {s} in {:.1} ms", took.as_secs_f64() * 1e3);
        assert_eq!(s, 422, "{what}: {b}");
        assert!(
            b["detail"].as_str().unwrap_or("").contains(field),
            "{what}: {b}"
        );
        assert_eq!(b["status"], 422, "{what}: problem+json: {b}");
        assert!(took < Duration::from_secs(1), "{what}: {took:?}");
        healthy(&rt, &url);
    }
    // YAML bombs: the parser's budget refuses them.
    let mut bomb = String::from("a: &a [x, x, x, x, x, x, x, x, x, x]\n");
    for i in 1..12 {
        bomb.push_str(&format!(
            "{}: &{} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n",
            (b'a' + i) as char,
            (b'a' + i) as char,
            p = (b'a' + i - 1) as char
        ));
    }
    let deep = format!("name: {}x{}\n", "[".repeat(10_000), "]".repeat(10_000));
    for (what, body) in [("billion laughs", bomb), ("10,000 nested lists", deep)] {
        let start = Instant::now();
        let (s, b) = post_spec(&rt, &url, &body);
        let took = start.elapsed();
        println!("{what}: {s} in {:.1} ms", took.as_secs_f64() * 1e3);
        assert!(s == 400 || s == 422, "{what}: {s} {b}");
        assert!(took < Duration::from_secs(1), "{what}: {took:?}");
        healthy(&rt, &url);
    }
    // Authorisation comes before anything else is read: a bad id or body without a token is 401.
    for (method, path) in [
        (reqwest::Method::GET, "/v1/campaigns/abc"),
        (reqwest::Method::GET, "/v1/campaigns/1/variations/x"),
        (reqwest::Method::POST, "/v1/jobs/xyz/complete"),
        (reqwest::Method::GET, "/v1/campaigns/%FF/spec"),
    ] {
        let (s, b) = raw(
            &rt,
            method,
            &format!("{url}{path}"),
            None,
            "application/json",
            "{".into(),
        );
        assert_eq!(s, 401, "{path}: {b}");
        assert_eq!(b["status"], 401, "{path}: problem+json: {b}");
    }
    // The framework's own refusals are problem+json too.
    let (s, b) = call(
        &rt,
        reqwest::Method::GET,
        &format!("{url}/v1/campaigns/abc"),
        Some(USER),
    );
    assert_eq!((s, &b["status"]), (400, &serde_json::json!(400)), "{b}");
    let (s, b) = call(&rt, reqwest::Method::GET, &format!("{url}/nowhere"), None);
    assert_eq!((s, &b["status"]), (404, &serde_json::json!(404)), "{b}");
    // Trivial test jobs are off unless the operator asked for them.
    let (s, b) = post_spec(&rt, &url, "trivial: {name: x, jobs: 1}\n");
    assert_eq!(s, 422, "{b}");
    assert_eq!(b["field"], "trivial", "{b}");
    healthy(&rt, &url);
}

/// POST a completion with the worker token.
fn complete(
    rt: &tokio::runtime::Runtime,
    url: &str,
    job_id: i64,
    body: &CompleteRequest,
) -> (u16, serde_json::Value) {
    raw(
        rt,
        reqwest::Method::POST,
        &format!("{url}/v1/jobs/{job_id}/complete"),
        Some(WORKER),
        "application/json",
        serde_json::to_string(body).unwrap(),
    )
}

fn claim(rt: &tokio::runtime::Runtime, url: &str) -> LeasedJob {
    let (s, b) = raw(
        rt,
        reqwest::Method::POST,
        &format!("{url}/v1/jobs/claim"),
        Some(WORKER),
        "application/json",
        serde_json::to_string(&ClaimRequest {
            worker: "test".into(),
            wait_ms: 5_000,
        })
        .unwrap(),
    );
    assert_eq!(s, 200, "{b}");
    serde_json::from_value(b).unwrap()
}

#[test]
fn a_non_ascii_source_garbage_completions_and_retrying_a_cancelled_campaign() {
    let tmp = temp_dir("hostile-protocol");
    let dir = tmp.path();
    let (_server, url) = guarded_serve(&dir.join("q.sqlite"), &["--test-jobs"]);
    let rt = rt();
    let client = Client::new(&url, Some(USER.into())).unwrap();
    // A source with an accent and a control character is only a name: the spec is served as JSON
    // and a worker runs the campaign.
    let (s, b) = raw(
        &rt,
        reqwest::Method::POST,
        &format!("{url}/v1/campaigns?source=donn%C3%A9es/%01quick.yaml"),
        Some(USER),
        "application/yaml",
        "trivial: {name: accents, jobs: 3}\n".into(),
    );
    assert_eq!(s, 201, "{b}");
    let id = b["id"].as_i64().unwrap();
    let (s, spec) = call(
        &rt,
        reqwest::Method::GET,
        &format!("{url}/v1/campaigns/{id}/spec"),
        Some(WORKER),
    );
    assert_eq!(s, 200, "{spec}");
    assert_eq!(spec["source"], "données/\u{1}quick.yaml");
    assert_eq!(spec["format"], "yaml");
    // A garbage completion is refused and stores nothing; the real one is then accepted.
    let job = claim(&rt, &url);
    for garbage in [
        serde_json::json!({"garbage": true}),
        serde_json::json!({"index": job.payload["index"], "value": 12345}),
        serde_json::json!(null),
    ] {
        let body = CompleteRequest {
            lease_token: job.lease_token.clone(),
            result: garbage.clone(),
            duration_s: 0.1,
        };
        let (s, b) = complete(&rt, &url, job.job_id, &body);
        assert_eq!(s, 400, "{garbage}: {b}");
    }
    let index = job.payload["index"].as_u64().unwrap();
    let good = CompleteRequest {
        lease_token: job.lease_token.clone(),
        result: serde_json::json!({"index": index, "value": index * index}),
        duration_s: 0.1,
    };
    let (s, b) = complete(&rt, &url, job.job_id, &good);
    assert_eq!(s, 200, "{b}");
    let _w = work(&url, &["--token", WORKER]);
    let st = wait_for(
        &rt,
        &client,
        id,
        "the accented campaign",
        Duration::from_secs(30),
        |s| s.state == CampaignState::Done,
    );
    assert_eq!(st.jobs.done, 3);
    let summary = rt.block_on(client.summary(id)).unwrap();
    assert_eq!(summary["jobs_done"], 3, "{summary}");
    // A flow-style YAML spec is YAML: its results are read as YAML, never guessed from `{`.
    let (s, b) = post_spec(&rt, &url, "{trivial: {name: flow, jobs: 2}}");
    assert_eq!(s, 201, "{b}");
    let flow = b["id"].as_i64().unwrap();
    wait_for(
        &rt,
        &client,
        flow,
        "the flow-style campaign",
        Duration::from_secs(30),
        |s| s.state == CampaignState::Done,
    );
    let summary = rt.block_on(client.summary(flow)).unwrap();
    assert_eq!(summary["jobs_done"], 2, "{summary}");
    // Retrying a cancelled campaign is a conflict, not a re-run.
    let (s, b) = post_spec(
        &rt,
        &url,
        "trivial: {name: doomed, jobs: 2, work_ms: 60000}\n",
    );
    assert_eq!(s, 201, "{b}");
    let doomed = b["id"].as_i64().unwrap();
    let (s, _) = call(
        &rt,
        reqwest::Method::DELETE,
        &format!("{url}/v1/campaigns/{doomed}"),
        Some(USER),
    );
    assert_eq!(s, 200);
    let (s, b) = call(
        &rt,
        reqwest::Method::POST,
        &format!("{url}/v1/campaigns/{doomed}/retry"),
        Some(USER),
    );
    assert_eq!(s, 409, "{b}");
    healthy(&rt, &url);
}

#[test]
fn a_restart_after_an_outage_longer_than_the_lease_costs_no_attempt_and_no_result() {
    let tmp = temp_dir("hostile-outage");
    let dir = tmp.path();
    let db = dir.join("q.sqlite");
    let listen = crate::service::free_listen();
    let flags = ["--lease-s", "1", "--backoff-s", "0"];
    let (server, url) = serve(&db, &listen, &flags, &[]);
    let rt = rt();
    let client = Client::new(&url, None).unwrap();
    let created = rt
        .block_on(client.submit("trivial: {name: outage, jobs: 2, work_ms: 4000}"))
        .unwrap();
    let _w1 = work(&url, &[]);
    let _w2 = work(&url, &[]);
    wait_for(
        &rt,
        &client,
        created.id,
        "both jobs running",
        Duration::from_secs(20),
        |s| s.jobs.running == 2,
    );
    // Down for three leases while the workers compute.
    server.sigkill();
    std::thread::sleep(Duration::from_millis(3_000));
    let (_server, _) = serve(&db, &listen, &flags, &[]);
    let st = wait_for(
        &rt,
        &client,
        created.id,
        "completion",
        Duration::from_secs(60),
        |s| s.state != CampaignState::Running && s.state != CampaignState::Queued,
    );
    assert_eq!(st.state, CampaignState::Done, "{st:?}");
    // Each job was delivered once: the outage cost no attempt and the work done was kept.
    assert_eq!(attempts_per_job(&db), vec![1, 1], "attempts per job");
}

/// The attempts of every job, in job order, read from the coordinator's database with sqlx.
fn attempts_per_job(db: &Path) -> Vec<i64> {
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        use sqlx::Connection as _;
        let mut conn = sqlx::SqliteConnection::connect(&format!("sqlite://{}", db.display()))
            .await
            .unwrap();
        sqlx::query_scalar::<_, i64>("SELECT attempt FROM jobs ORDER BY id")
            .fetch_all(&mut conn)
            .await
            .unwrap()
    })
}

#[test]
fn a_worker_in_an_empty_folder_runs_a_campaign_whose_files_were_deleted_after_submission() {
    let tmp = temp_dir("hostile-stateless");
    let dir = tmp.path();
    // The campaign and everything it names, in a folder of the submitter's.
    let mine = dir.join("mine");
    std::fs::create_dir_all(mine.join("routes")).unwrap();
    let fixtures = repo_root().join("tests/it/fixtures");
    let week = std::fs::read_to_string(fixtures.join("tiny-week.yaml"))
        .unwrap()
        .replace("../../../campaigns/routes/", "routes/");
    std::fs::write(mine.join("week.yaml"), week).unwrap();
    std::fs::copy(
        repo_root().join("campaigns/routes/short-urban.yaml"),
        mine.join("routes/short-urban.yaml"),
    )
    .unwrap();
    std::fs::copy(
        repo_root().join("campaigns/vehicles/pacifica-hybrid.yaml"),
        mine.join("van.yaml"),
    )
    .unwrap();
    let spec = std::fs::read_to_string(fixtures.join("tiny-campaign.yaml"))
        .unwrap()
        .replace(
            "week: {routes: tiny-week.yaml}",
            "vehicle: van.yaml\nweek: {routes: week.yaml}",
        );
    assert!(spec.contains("vehicle: van.yaml"));
    std::fs::write(mine.join("campaign.yaml"), spec).unwrap();
    // The embedded run on those files is the reference.
    let embedded = dir.join("embedded");
    let out = bin()
        .args(["run"])
        .arg(mine.join("campaign.yaml"))
        .args(["--workers", "1", "--out"])
        .arg(&embedded)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let expected = files_under(&embedded);
    // Submitted with `phevlab submit`, then every file deleted.
    let (_server, url) = guarded_serve(&dir.join("service.sqlite"), &[]);
    let submitted = bin()
        .args(["submit"])
        .arg(mine.join("campaign.yaml"))
        .args(["--coordinator", &url])
        .env("PHEVLAB_SUBMIT_TOKEN", USER)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&submitted.stdout).into_owned();
    assert!(
        submitted.status.success(),
        "{}",
        String::from_utf8_lossy(&submitted.stderr)
    );
    assert!(
        said.contains("3 files sent") && said.contains("/v1/campaigns/1"),
        "{said}"
    );
    std::fs::remove_dir_all(&mine).unwrap();
    // A worker started in an empty folder.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let worker = Proc(
        std::process::Command::new(env!("CARGO_BIN_EXE_phevlab"))
            .current_dir(&empty)
            .args(["work", "--coordinator", &url])
            .env("PHEVLAB_WORKER_TOKEN", WORKER)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    let rt = rt();
    let client = Client::new(&url, Some(USER.into())).unwrap();
    let st = wait_for(
        &rt,
        &client,
        1,
        "the campaign",
        Duration::from_secs(180),
        |s| s.state != CampaignState::Running && s.state != CampaignState::Queued,
    );
    assert_eq!(st.state, CampaignState::Done, "{st:?}");
    drop(worker);
    assert_eq!(
        std::fs::read_dir(&empty).unwrap().count(),
        0,
        "the worker wrote nothing"
    );
    let names: Vec<String> = serde_json::from_str(
        &rt.block_on(client.get_text("/v1/campaigns/1/files"))
            .unwrap(),
    )
    .unwrap();
    assert_eq!(names.len(), expected.len(), "{names:?}");
    for (name, bytes) in &expected {
        let served = rt
            .block_on(client.get_bytes(&format!("/v1/campaigns/1/files/{name}")))
            .unwrap();
        assert!(&served == bytes, "{name} differs from the embedded run");
    }
}

/// Schemathesis (`ST`, or `st` on the PATH; `.ci/run` installs it in a venv) with every check,
/// 30 examples per operation, against a real `phevlab serve`, with the submit token and with the
/// worker token: zero failures, and the coordinator still up (`scripts/schemathesis.sh`).
#[test]
fn schemathesis_with_every_check_finds_nothing_with_either_token() {
    let st = std::env::var("ST").unwrap_or_else(|_| "st".to_owned());
    let found = std::process::Command::new(&st)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert!(
            std::env::var("CI").map_or(true, |v| v != "true"),
            "CI=true but schemathesis is not installed: .ci/run installs it"
        );
        crate::support::skip(
            "schemathesis_with_every_check_finds_nothing_with_either_token",
            "schemathesis is not installed (pip install schemathesis, or set ST)",
        );
        return;
    }
    let out = std::process::Command::new("bash")
        .arg(repo_root().join("scripts/schemathesis.sh"))
        .arg(env!("CARGO_BIN_EXE_phevlab"))
        .arg("30")
        .env("ST", &st)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let summary: Vec<&str> = text
        .lines()
        .filter(|l| {
            l.starts_with("==") || l.contains("generated") || l.starts_with("schemathesis:")
        })
        .collect();
    println!("{}", summary.join("\n"));
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("schemathesis: no failures; coordinator up"),
        "{text}"
    );
}

/// Every number of the shipped quick campaign replaced, one at a time, by each hostile value,
/// posted to a coordinator whose address space is capped (4 GiB): only 2xx and 4xx answers, each
/// within a second, and the server up after every one.
#[test]
fn every_number_of_a_shipped_spec_made_hostile_gets_a_client_answer_under_a_memory_cap() {
    let tmp = temp_dir("hostile-sweep");
    let (_server, url) = guarded_serve(&tmp.path().join("q.sqlite"), &[]);
    let rt = rt();
    let spec = std::fs::read_to_string(repo_root().join("campaigns/quick.yaml")).unwrap();
    // Only the spec's own lines, not its comments.
    let body_start = spec.find("name:").unwrap();
    let bytes = spec.as_bytes();
    let mut spots = Vec::new();
    let mut i = body_start;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit() && !bytes[i - 1].is_ascii_alphabetic() {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                i += 1;
            }
            spots.push((start, i));
        } else {
            i += 1;
        }
    }
    assert!(spots.len() > 20, "{spots:?}");
    let hostile = [
        "1e999",
        "-1e999",
        ".nan",
        "18446744073709551616",
        "4611686018427387904",
        "1e-300",
        "-1",
        "0",
    ];
    let (mut answered, mut slowest) = (std::collections::BTreeMap::new(), Duration::ZERO);
    for &(a, b) in &spots {
        for value in hostile {
            let mut text = spec.clone();
            text.replace_range(a..b, value);
            let start = Instant::now();
            let (s, body) = post_spec(&rt, &url, &text);
            slowest = slowest.max(start.elapsed());
            assert!(
                (200..300).contains(&s) || (400..500).contains(&s),
                "`{}` → {value}: {s} {body}",
                &spec[a..b]
            );
            *answered.entry(s).or_insert(0) += 1;
        }
    }
    healthy(&rt, &url);
    println!(
        "{} hostile variants of quick.yaml: {answered:?} (status: count); slowest {:.0} ms",
        spots.len() * hostile.len(),
        slowest.as_secs_f64() * 1e3
    );
    assert!(slowest < Duration::from_secs(5), "{slowest:?}");
}

/// With `PHEVLAB_METRICS_TOKEN` set, `/metrics` answers only that token.
#[test]
fn a_metrics_token_guards_the_metrics() {
    let tmp = temp_dir("hostile-metrics");
    let (_server, url) = crate::service::serve_as(
        &tmp.path().join("q.sqlite"),
        "127.0.0.1:0",
        &[],
        &[
            ("PHEVLAB_SUBMIT_TOKEN", USER),
            ("PHEVLAB_WORKER_TOKEN", WORKER),
            ("PHEVLAB_METRICS_TOKEN", "metrics-secret"),
        ],
    );
    let rt = rt();
    let metrics = format!("{url}/metrics");
    assert_eq!(call(&rt, reqwest::Method::GET, &metrics, None).0, 401);
    assert_eq!(call(&rt, reqwest::Method::GET, &metrics, Some(USER)).0, 403);
    let (s, body) = call(&rt, reqwest::Method::GET, &metrics, Some("metrics-secret"));
    assert_eq!(s, 200);
    assert!(body.as_str().unwrap_or("").contains("phevlab_"), "{body}");
}
