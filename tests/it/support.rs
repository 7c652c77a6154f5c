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
pub fn reference_data() -> Option<PathBuf> {
    let p = repo_root().join("../shared/data");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!(
            "SKIP: ../shared/data is absent, so this comparison with reference data did not run"
        );
        None
    }
}

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("phevlab-it-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    std::fs::create_dir_all(&p).expect("create temp dir");
    p
}

/// Runs the real binary with `args`.
pub fn phevlab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phevlab"))
        .args(args)
        .current_dir(repo_root())
        .output()
        .expect("run phevlab")
}
