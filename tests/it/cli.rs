//! A new user's first hour, end to end with the real binary: named cycles from any folder, one
//! route validation for `simulate` and `solve`, output paths checked before the work, one range
//! per quantity for every numeric flag, one error chain per failure, help and explanations,
//! `phevlab validate`, and temporary folders that remove themselves.

use std::path::{Path, PathBuf};

use crate::support::{failure, phevlab, repo_root, success, success_in, temp_dir};

/// A 300 m route (30 stages): solves in well under a second.
fn tiny_route(dir: &Path) -> PathBuf {
    let path = dir.join("tiny.yaml");
    std::fs::write(
        &path,
        "name: tiny\nlength_m: 300\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\n",
    )
    .unwrap();
    path
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn a_named_cycle_works_from_a_folder_outside_the_repository() {
    let elsewhere = temp_dir("elsewhere");
    let out = success_in(
        elsewhere.path(),
        &["simulate", "--cycle", "udds", "--soc0", "0.9", "--json"],
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["travel_time_s"], 1369.0);
    let distance_m = v["distance_m"].as_f64().unwrap();
    assert!((distance_m - 11_990.0).abs() < 60.0, "{distance_m}");
    for cycle in ["hwfet", "us06", "ftp75", "mct"] {
        success_in(
            elsewhere.path(),
            &["simulate", "--cycle", cycle, "--soc0", "0.9", "--json"],
        );
    }
}

#[test]
fn a_route_too_short_or_with_close_stops_is_refused_by_simulate_and_solve_alike() {
    let dir = temp_dir("route-check");
    let short = dir.path().join("three-metres.yaml");
    std::fs::write(
        &short,
        "name: short\nlength_m: 3\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\n",
    )
    .unwrap();
    let close = dir.path().join("close.yaml");
    std::fs::write(
        &close,
        "name: close\nlength_m: 1000\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\nstops:\n  - {at_m: 100, kind: stop_sign}\n  - {at_m: 105, kind: stop_sign}\n",
    )
    .unwrap();
    for (route, expected) in [
        (&short, vec!["three-metres.yaml", "3 m long", "[20,"]),
        (
            &close,
            vec!["close.yaml", "at_m = 105", "105 m", "100 m", "20 m apart"],
        ),
    ] {
        let r = route.to_str().unwrap();
        let from_simulate = failure(&["simulate", "--route", r, "--soc0", "0.5"]);
        let from_solve = failure(&["solve", "--route", r, "--soc0", "0.5", "--gamma", "0.4"]);
        assert_eq!(
            from_simulate, from_solve,
            "one validation gives one message"
        );
        for part in expected {
            assert!(from_simulate.contains(part), "`{part}` in {from_simulate}");
        }
    }
}

#[test]
fn output_paths_are_checked_before_any_work() {
    let dir = temp_dir("outputs");
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "not a folder").unwrap();
    let under_file = blocker.join("f.svg");
    // The output is refused before the (missing) route is even read.
    for (args, flag) in [
        (
            vec![
                "pareto",
                "--route",
                "missing.yaml",
                "--soc0",
                "0.5",
                "--svg",
                under_file.to_str().unwrap(),
            ],
            "--svg",
        ),
        (
            vec![
                "solve",
                "--route",
                "missing.yaml",
                "--soc0",
                "0.5",
                "--gamma",
                "0.4",
                "--out",
                "t.txt",
            ],
            "--out",
        ),
        (
            vec![
                "solve",
                "--route",
                "missing.yaml",
                "--soc0",
                "0.5",
                "--gamma",
                "0.4",
                "--export-problem",
                blocker.to_str().unwrap(),
            ],
            "--export-problem",
        ),
        (
            vec![
                "simulate",
                "--cycle",
                "udds",
                "--soc0",
                "0.5",
                "--out",
                "series.txt",
            ],
            "--out",
        ),
    ] {
        let err = failure(&args);
        assert!(
            err.contains(flag) && !err.contains("missing.yaml"),
            "{args:?}: {err}"
        );
    }
    assert!(
        failure(&["simulate", "--cycle", "udds", "--soc0", "0.5", "--out", "t.txt"])
            .contains(".csv")
    );
}

#[test]
fn outputs_create_their_folders_and_dash_is_standard_output() {
    let dir = temp_dir("outputs-ok");
    let route = tiny_route(dir.path());
    let nested = dir.path().join("new/deeper");
    let (csv, svg, export) = (
        nested.join("t.csv"),
        nested.join("pictures/t.svg"),
        nested.join("problem"),
    );
    success(&[
        "solve",
        "--route",
        route.to_str().unwrap(),
        "--soc0",
        "0.5",
        "--gamma",
        "0.4",
        "--out",
        csv.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
        "--export-problem",
        export.to_str().unwrap(),
    ]);
    assert!(std::fs::read_to_string(&csv).unwrap().starts_with("s_m,"));
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    assert!(export.join("problem.json").is_file());
    // Nothing half-written is left beside the results.
    for folder in [&nested, &nested.join("pictures")] {
        for entry in std::fs::read_dir(folder).unwrap() {
            let name = entry.unwrap().file_name();
            assert!(
                !name.to_string_lossy().ends_with(".partial"),
                "{name:?} left behind"
            );
        }
    }
    // `--out -`: the series on stdout, the summary on stderr.
    let out = success(&["simulate", "--cycle", "us06", "--soc0", "0.5", "--out", "-"]);
    let stdout = text(&out.stdout);
    assert!(
        stdout.starts_with("time_s,"),
        "{}",
        &stdout[..80.min(stdout.len())]
    );
    assert_eq!(stdout.lines().count(), 601, "header + one row per 1 s step");
    assert!(text(&out.stderr).contains("fuel-only"));
}

#[test]
fn every_numeric_flag_takes_a_negative_number_and_answers_with_its_range() {
    let route = repo_root().join("campaigns/routes/short-urban.yaml");
    let r = route.to_str().unwrap();
    let solve = |flag: &str, value: &str| {
        failure(&[
            "solve", "--route", r, "--soc0", "0.5", "--gamma", "0.4", flag, value,
        ])
    };
    for (err, expected) in [
        (
            failure(&[
                "simulate", "--cycle", "udds", "--soc0", "0.5", "--aux-w", "-6",
            ]),
            "allowed [0, 20000] W",
        ),
        (solve("--aux-w", "-6"), "allowed [0, 20000] W"),
        (solve("--aux-w", "1e6"), "allowed [0, 20000] W"),
        (
            solve("--soc-terminal", "-0.1"),
            "soc_terminal: -0.1 is out of range; allowed [0.2583, 0.9]",
        ),
        (solve("--fuel-norm-gps", "-1"), "allowed (0, 100] g/s"),
        (solve("--memory-mib", "-5"), "allowed [1, 1048576] MiB"),
        (
            failure(&["solve", "--route", r, "--soc0", "0.5", "--gamma", "-0.5"]),
            "allowed [0, 1]",
        ),
        (
            failure(&["bench", "sim", "--runs", "-3"]),
            "allowed [1, 10000000] runs",
        ),
        (
            failure(&["bench", "sim", "--runs", "0"]),
            "allowed [1, 10000000] runs",
        ),
        (
            failure(&[
                "pareto", "--route", r, "--soc0", "0.5", "--gammas", "0.2,-0.1",
            ]),
            "allowed [0, 1]",
        ),
        (
            failure(&[
                "compare",
                "--route",
                r,
                "--soc0",
                "0.5",
                "--baseline-dt-s",
                "-1",
            ]),
            "allowed (0, 2] s",
        ),
    ] {
        assert!(err.contains(expected), "`{expected}` in {err}");
        assert!(!err.contains("unexpected argument"), "{err}");
    }
}

#[test]
fn one_error_chain_names_the_file_once_with_no_library_advice() {
    let dir = temp_dir("messages");
    let duplicate = dir.path().join("duplicate.yaml");
    std::fs::write(
        &duplicate,
        "name: x\nlength_m: 1000\nlength_m: 1000\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\n",
    )
    .unwrap();
    let err = failure(&[
        "solve",
        "--route",
        duplicate.to_str().unwrap(),
        "--soc0",
        "0.5",
        "--gamma",
        "0.4",
    ]);
    assert_eq!(err.matches("error:").count(), 1, "{err}");
    let first_line = err.lines().next().unwrap();
    assert_eq!(first_line.matches("duplicate.yaml").count(), 1, "{err}");
    assert!(
        err.contains("duplicate.yaml:3:1"),
        "the snippet names the file: {err}"
    );
    for absent in ["<input>", "DuplicateKeyPolicy", "Options"] {
        assert!(!err.contains(absent), "`{absent}` in {err}");
    }
    // Ranges in the file's own units: a capacity in Ah gets Ah, a grid in percent gets percent.
    let vehicle_yaml =
        std::fs::read_to_string(repo_root().join("campaigns/vehicles/pacifica-hybrid.yaml"))
            .unwrap()
            .replace(
                "capacity: {value: 47.7, unit: Ah",
                "capacity: {value: -3, unit: Ah",
            );
    let vehicle = dir.path().join("vehicle.yaml");
    std::fs::write(&vehicle, vehicle_yaml).unwrap();
    let err = failure(&[
        "simulate",
        "--cycle",
        "udds",
        "--soc0",
        "0.5",
        "--vehicle",
        vehicle.to_str().unwrap(),
    ]);
    assert!(
        err.contains("battery.capacity") && err.contains("] Ah"),
        "{err}"
    );
    let grid_yaml = std::fs::read_to_string(repo_root().join("campaigns/grids/thesis.yaml"))
        .unwrap()
        .replace("min_percent: 20", "min_percent: -5");
    let grid = dir.path().join("grid.yaml");
    std::fs::write(&grid, grid_yaml).unwrap();
    let route = tiny_route(dir.path());
    let err = failure(&[
        "solve",
        "--route",
        route.to_str().unwrap(),
        "--soc0",
        "0.5",
        "--gamma",
        "0.4",
        "--grid",
        grid.to_str().unwrap(),
    ]);
    assert!(
        err.contains("min_percent -5") && err.contains("100 %"),
        "{err}"
    );
    assert_eq!(err.matches("grid").count(), 2, "`grid: <file>` once: {err}");
}

#[test]
fn help_and_output_explain_themselves() {
    let err = failure(&["simulate", "--soc0", "0.5"]);
    assert!(err.contains("--cycle") && err.contains("--route"), "{err}");
    let help = text(&phevlab(&["bench", "--help"]).stdout);
    assert!(help.contains("about a minute"), "{help}");
    let dir = temp_dir("explain");
    let route = tiny_route(dir.path());
    let out = phevlab(&[
        "solve",
        "--route",
        route.to_str().unwrap(),
        "--soc0",
        "0.5",
        "--gamma",
        "0.4",
    ]);
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("summed along the trajectory")
            && stdout.contains("backward pass predicted"),
        "{stdout}"
    );
    let out = phevlab(&["simulate", "--cycle", "hwfet", "--soc0", "0.26"]);
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("fuel-only economy") && stdout.contains("battery energy not counted"),
        "{stdout}"
    );
}

#[test]
fn validate_prints_the_table_and_why_its_numbers_differ_from_the_thesis() {
    let out = success(&["validate"]);
    let stdout = text(&out.stdout);
    for part in [
        "1. Table 2.2",
        "3032.1",
        "Why the numbers differ",
        "mpg from fuel alone",
        "Wh/mi",
        "2. EPA unadjusted",
        "3. Charge-depleting",
    ] {
        assert!(stdout.contains(part), "`{part}` missing in\n{stdout}");
    }
    // The MCT charge-sustaining reason quotes the thesis's implied fuel economy (about 16.5 mpg).
    let reason = stdout
        .lines()
        .find(|l| l.contains("mct CS") && l.contains("mpg from fuel alone"))
        .expect("a reason for the MCT CS fuel");
    assert!(reason.contains("16."), "{reason}");
    // With the reference data, EPA's measured results are compared (section 2).
    if crate::support::reference_data(
        "cli::validate_prints_the_table_and_why_its_numbers_differ_from_the_thesis (EPA part)",
    )
    .is_some()
    {
        assert_eq!(stdout.matches("against EPA").count(), 3, "{stdout}");
    }
}

#[test]
fn a_closed_standard_output_ends_quietly() {
    use std::io::Read as _;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_phevlab"))
        .args(["simulate", "--cycle", "mct", "--soc0", "0.5", "--out", "-"])
        .current_dir(repo_root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = [0u8; 16];
    child.stdout.take().unwrap().read_exact(&mut first).unwrap();
    // The read end is dropped here: the binary's next writes fail with a broken pipe.
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}: {stderr}");
    assert!(
        !stderr.contains("panicked") && !stderr.contains("error"),
        "{stderr}"
    );
}

#[test]
fn test_folders_remove_themselves() {
    let dir = temp_dir("self-removing");
    let path = dir.path().to_path_buf();
    std::fs::write(path.join("x"), "x").unwrap();
    drop(dir);
    assert!(!path.exists(), "{} left behind", path.display());
}

#[test]
fn progress_is_not_drawn_when_standard_error_is_not_a_terminal() {
    let dir = temp_dir("progress");
    let route = tiny_route(dir.path());
    let out = success(&[
        "pareto",
        "--route",
        route.to_str().unwrap(),
        "--soc0",
        "0.5",
        "--gammas",
        "0.2,0.8",
    ]);
    let stderr = text(&out.stderr);
    assert!(
        !stderr.contains('\u{1b}') && !stderr.contains("left"),
        "a bar was drawn into a pipe: {stderr:?}"
    );
    assert!(text(&out.stdout).contains("SoC0 = 50.0 %"));
}
