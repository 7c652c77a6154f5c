use super::*;

/// Evaluates `script` and checks variable `name` against `expected` (rows of values), or that it
/// was left unevaluated when `expected` is None.
fn check(script: &str, name: &str, expected: Option<&[&[f64]]>) {
    let f = AdvisorFile::parse(script, "t.m");
    match (f.data(name), expected) {
        (Ok(m), Some(rows)) => {
            assert_eq!(
                (m.rows, m.cols),
                (rows.len(), rows[0].len()),
                "{name}: shape"
            );
            for (r, row) in rows.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    assert!(
                        (m.at(r, c) - v).abs() <= 1e-12 * v.abs().max(1.0),
                        "{name}[{r},{c}] = {} vs {v}",
                        m.at(r, c)
                    );
                }
            }
        }
        (Err(e), None) => assert!(e.to_string().contains("t.m"), "{e}"),
        (Ok(m), None) => panic!("{name} should not evaluate, got {m:?}"),
        (Err(e), Some(_)) => panic!("{name}: {e}"),
    }
}

#[test]
fn scaled_row_vectors_with_continuations_evaluate() {
    check(
        "x=[1000 2000 ...\n   3000]*2*pi/60; % rpm to rad/s\n",
        "x",
        Some(&[&[
            1000.0 * std::f64::consts::PI / 30.0,
            2000.0 * std::f64::consts::PI / 30.0,
            100.0 * std::f64::consts::PI,
        ]]),
    );
    check(
        "k=1.356;\ny=[6.3 12.5]*k;\n",
        "y",
        Some(&[&[6.3 * 1.356, 12.5 * 1.356]]),
    );
    check(
        "t=[-1.5 -0.5 0.0...\n 0.5, 1e1];",
        "t",
        Some(&[&[-1.5, -0.5, 0.0, 0.5, 10.0]]),
    );
}

#[test]
fn matrices_split_rows_at_newlines_and_semicolons() {
    check(
        "m = [\n1\t2 3\n4 5 6\n];",
        "m",
        Some(&[&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]]),
    );
    check(
        "m = 0.01*[...\n.5 1; 2 3];",
        "m",
        Some(&[&[0.005, 0.01], &[0.02, 0.03]]),
    );
}

#[test]
fn spaces_separate_elements_but_not_binary_operators() {
    check("a=[1 -2];", "a", Some(&[&[1.0, -2.0]]));
    check("a=[1 - 2];", "a", Some(&[&[-1.0]]));
    check("a=[1-2 (3 -1)*2];", "a", Some(&[&[-1.0, 4.0]]));
    check("a=-1*[2 3].*[4 5] + 1;", "a", Some(&[&[-7.0, -14.0]]));
    check("a=2^3; b=[1 2].^2;", "b", Some(&[&[1.0, 4.0]]));
}

#[test]
fn function_calls_indexing_and_strings_are_recorded_but_not_evaluated() {
    let script = "d='a (string) % not a comment';\nz=zeros(3);\n[T,w]=meshgrid(x,y);\nv=[1 2];\nu=v(2);\nif v==1\nend\n";
    check(script, "z", None);
    check(script, "u", None);
    check(script, "v", Some(&[&[1.0, 2.0]]));
    let f = AdvisorFile::parse(script, "t.m");
    let err = f.data("z").unwrap_err().to_string();
    assert!(err.contains("line 2") && err.contains("zeros"), "{err}");
    assert!(f
        .data("nothere")
        .unwrap_err()
        .to_string()
        .contains("not assigned"));
}

#[test]
fn the_first_assignment_is_the_data_and_later_derivations_do_not_replace_it() {
    check(
        "a=[1 2];\nb=a*2;\na=[fliplr(a) a];\nc=a*2;\n",
        "a",
        Some(&[&[1.0, 2.0]]),
    );
    // After an unevaluable reassignment the variable is unknown to later expressions.
    check("a=[1 2];\nb=a*2;\na=[fliplr(a) a];\nc=a*2;\n", "c", None);
    check("a=[1 2];\nb=a*2;\n", "b", Some(&[&[2.0, 4.0]]));
}

#[test]
fn ragged_or_garbled_matrices_are_errors_not_panics() {
    check("m=[1 2; 3];", "m", None);
    check("m=[1 2", "m", None);
    check("m=[1 2]*[3 4];", "m", None);
    check("m=(1+;", "m", None);
    check("m=1e;", "m", None);
    for garbage in [
        "]]]=[[[",
        "a=",
        "=5",
        "a=[;;]",
        "x=...",
        "'",
        "a=[1 2]+[1 2 3];",
        "a=....5",
    ] {
        let _ = AdvisorFile::parse(garbage, "g.m");
    }
}

#[test]
fn an_engine_map_in_g_per_kwh_is_converted_to_grams_per_second() {
    let script = "fc_map_spd=[100 200];\nfc_map_trq=[10 20 30];\nfc_fuel_map_gpkWh=[\n300 300 300\n250 250 250];\n[T,w]=meshgrid(fc_map_trq,fc_map_spd);\nfc_map_kW=T.*w/1000;\nfc_fuel_map=fc_fuel_map_gpkWh.*fc_map_kW/3600;\nfc_max_trq=[30 30];\nfc_fuel_lhv=42.6*1000;\n";
    let map = AdvisorFile::parse(script, "fc.m").engine_map().unwrap();
    // 200 rad/s × 20 N·m = 4 kW at 250 g/kWh = 1000 g/h.
    assert!((map.fuel_gps[4] - 1000.0 / 3600.0).abs() < 1e-12);
    assert!((map.efficiency(1, 1) - 3600.0 / (250.0 * 42.6)).abs() < 1e-12);
    let bad = script.replace("250 250 250", "250 250");
    let err = AdvisorFile::parse(&bad, "fc.m")
        .engine_map()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("fc.m") && err.contains("fc_fuel_map_gpkWh"),
        "{err}"
    );
}
