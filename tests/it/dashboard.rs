//! The dashboard in a real headless Chromium: a real `phevlab serve` on loopback (with submit,
//! worker and read tokens) and a real `phevlab work`, driven by `tests/dashboard/dashboard.py`
//! (Playwright for Python on Debian's `chromium`). The script checks the pages against the API
//! and prints what it measured (completion-to-page latency, page weights); screenshots of every
//! page at 1280×800 and on a phone go to `target/dashboard-screenshots/`.
//!
//! Without chromium or Playwright the test prints a visible `SKIP:`; under `CI=true` (where
//! `.ci/run` installs both) it fails instead.

use std::path::PathBuf;
use std::process::Command;

use crate::service::{serve, work};
use crate::support::{repo_root, skip, temp_dir};

const TEST: &str = "the_dashboard_in_headless_chromium_shows_submits_fails_cancels_and_escapes";

/// The Python with Playwright: `PHEVLAB_BROWSER_PYTHON`, else the CI venv under `target/`,
/// else `python3`; and the browser: `CHROMIUM`, else `/usr/bin/chromium`.
fn browser() -> Result<(PathBuf, PathBuf), String> {
    let python = std::env::var_os("PHEVLAB_BROWSER_PYTHON")
        .map(PathBuf::from)
        .or_else(|| {
            let venv = repo_root().join("target/ci-venv/bin/python");
            venv.is_file().then_some(venv)
        })
        .unwrap_or_else(|| PathBuf::from("python3"));
    let chromium = std::env::var_os("CHROMIUM")
        .map_or_else(|| PathBuf::from("/usr/bin/chromium"), PathBuf::from);
    if !chromium.is_file() {
        return Err(format!(
            "no chromium at {} (apt-get install chromium, or set CHROMIUM)",
            chromium.display()
        ));
    }
    let has_playwright = Command::new(&python)
        .args(["-c", "import playwright.sync_api"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_playwright {
        return Err(format!(
            "{} cannot import playwright (pip install playwright, or set PHEVLAB_BROWSER_PYTHON)",
            python.display()
        ));
    }
    Ok((python, chromium))
}

/// Writes a line past the harness's capture, so measurements show in the default output.
fn say(line: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

#[test]
fn the_dashboard_in_headless_chromium_shows_submits_fails_cancels_and_escapes() {
    let (python, chromium) = match browser() {
        Ok(found) => found,
        Err(reason) => {
            assert!(
                std::env::var("CI").map_or(true, |v| v != "true"),
                "CI=true but the browser test cannot run: {reason}; .ci/run installs chromium and playwright"
            );
            skip(TEST, &reason);
            return;
        }
    };
    let tmp = temp_dir("dashboard");
    let (submit, worker_token, read) =
        ("dash-submit-t0ken", "dash-worker-t0ken", "dash-read-t0ken");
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
    let _worker = work(
        &url,
        &["--token", worker_token, "--threads", "2", "--grace-s", "0"],
    );
    let screenshots = repo_root().join("target/dashboard-screenshots");
    let out = Command::new(&python)
        .arg(repo_root().join("tests/dashboard/dashboard.py"))
        .args([
            "--url",
            &url,
            "--submit-token",
            submit,
            "--read-token",
            read,
        ])
        .arg("--campaign")
        .arg(repo_root().join("campaigns/quick.yaml"))
        .arg("--out")
        .arg(&screenshots)
        .arg("--chromium")
        .arg(&chromium)
        .output()
        .expect("run the browser test script");
    let stdout = String::from_utf8_lossy(&out.stdout);
    for line in stdout.lines().filter(|l| {
        l.starts_with("MEASURED") || l.starts_with("dashboard:") || l.starts_with("FAILED")
    }) {
        say(&format!("{TEST}: {line}"));
    }
    say(&format!("{TEST}: screenshots in {}", screenshots.display()));
    assert!(
        out.status.success(),
        "the browser test failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("dashboard: all"), "{stdout}");
}
