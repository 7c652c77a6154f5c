//! Helpers shared by the integration tests.

use std::path::PathBuf;
use std::process::{Command, Output};

/// The repository root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("phevlab/ has a parent")
        .to_path_buf()
}

/// `../shared/data` beside the repository, when present (CI has it; a fresh clone may not).
///
/// Where it is absent, `check` is skipped visibly: a `SKIP:` line naming it goes straight to the
/// process's standard error, which the test harness does not capture, so it shows in the default
/// `cargo test` output. Under CI (`CI=true`), which has the data, a missing copy fails instead.
pub fn reference_data(check: &str) -> Option<PathBuf> {
    let p = repo_root().join("../shared/data");
    if p.is_dir() {
        return Some(p);
    }
    assert!(
        std::env::var("CI").map_or(true, |v| v != "true"),
        "{check}: CI=true but ../shared/data is absent; CI must run the comparisons with reference data, not skip them"
    );
    skip(check, "../shared/data is absent beside the repository");
    None
}

/// Announces a skipped check on the real standard error (not the harness's captured one).
pub fn skip(check: &str, reason: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "SKIP: {check}: {reason}");
}

/// A fresh temporary folder for one test, removed with everything in it when dropped.
pub fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("phevlab-it-{name}-"))
        .tempdir()
        .expect("create temp dir")
}

/// Runs the real binary with `args` in the repository root.
pub fn phevlab(args: &[&str]) -> Output {
    phevlab_in(&repo_root(), args)
}

/// Runs the real binary with `args` in `dir`.
pub fn phevlab_in(dir: &std::path::Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phevlab"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run phevlab")
}

/// Runs the real binary with `args` in the repository root; it must succeed (its standard
/// error is shown if not).
pub fn success(args: &[&str]) -> Output {
    success_in(&repo_root(), args)
}

/// Runs the real binary with `args` in `dir`; it must succeed.
pub fn success_in(dir: &std::path::Path, args: &[&str]) -> Output {
    let out = phevlab_in(dir, args);
    assert!(
        out.status.success(),
        "phevlab {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Standard error of a run that must fail (exit code 1 or clap's 2), checked for no panic.
pub fn failure(args: &[&str]) -> String {
    let out = phevlab(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "phevlab {args:?} must fail");
    assert!(!err.contains("panicked"), "phevlab {args:?}: {err}");
    err
}
