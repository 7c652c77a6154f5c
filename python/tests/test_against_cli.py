"""Every function of the package against the command line on the same input: the same numbers
to the last digit (both print f64 through the same serialiser, so equal JSON numbers are equal
floats), the same per-step and per-node columns, the same campaign files byte for byte."""

from __future__ import annotations

import csv
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import phevlab
from conftest import ROOT, without

ROUTE19 = "campaigns/routes/route19.yaml"
SHORT_URBAN = "campaigns/routes/short-urban.yaml"
QUICK = "campaigns/quick.yaml"
# The solve's wall times; every other number must be equal.
SOLVE_TIMES = ["backward_s", "forward_s", "solve_s"]


def csv_columns(text: str) -> dict:
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], rows[1:]
    return {name: [row[i] for row in body] for i, name in enumerate(header)}


def check_columns(arrays: dict, text: str, text_columns=()) -> None:
    """The arrays equal the CSV's columns value for value (a float parsed from Rust's shortest
    representation is the f64 that was written)."""
    columns = csv_columns(text)
    assert set(columns) == set(arrays), set(columns) ^ set(arrays)
    for name, values in columns.items():
        got = arrays[name]
        if name in text_columns:
            assert list(got) == values, name
        elif got.dtype == bool:
            assert np.array_equal(got, np.array([v == "1" for v in values])), name
        else:
            assert np.array_equal(got, np.array([float(v) for v in values])), name


@pytest.mark.parametrize(
    "cycle, soc0",
    [("udds", 0.9), ("ftp75", 0.3), ("mct", 0.5), ("us06", 0.2583)],
)
def test_simulate_equals_the_cli_summary_and_series(cli, tmp_path, cycle, soc0):
    out = tmp_path / "series.csv"
    want = cli.json(
        "simulate", "--cycle", cycle, "--soc0", str(soc0), "--json", "--out", str(out)
    )
    got = phevlab.simulate(cycle, soc0=soc0)
    assert got.summary == want
    check_columns(got.series, out.read_text())
    assert got.mpge == want["mpge"] and got.fuel_g == want["fuel_g"]
    frame = got.to_pandas()
    assert list(frame.columns) == list(got.series) and len(frame) == len(got.series["time_s"])


def test_simulate_on_a_route_with_settings_equals_the_cli(cli):
    want = cli.json(
        "simulate", "--route", ROUTE19, "--soc0", "0.5", "--driver", "aggressive",
        "--aux-w", "1500", "--dt-s", "0.5", "--strategy", "electric-only", "--json",
    )
    got = phevlab.simulate(
        route=ROOT / ROUTE19, soc0=0.5, driver="aggressive", aux_w=1500, dt_s=0.5,
        strategy="electric-only",
    )
    assert got.summary == want


def test_an_array_of_speeds_is_the_same_cycle_as_its_csv(cli, tmp_path):
    udds = phevlab.simulate("udds", soc0=0.6)
    lines = (ROOT / "crates/phevlab-model/data/cycles/udds.csv").read_text().splitlines()[1:]
    speeds = np.array([float(line.split(",")[1]) for line in lines])
    path = tmp_path / "mine.csv"
    path.write_text("time_s,speed_mps\n" + "".join(f"{i},{float(v)!r}\n" for i, v in enumerate(speeds)))
    want = cli.json("simulate", "--cycle", str(path), "--soc0", "0.6", "--json")
    got = phevlab.simulate(speeds, soc0=0.6)
    assert without(got.summary, ["trace"]) == without(want, ["trace"])
    assert without(got.summary, ["trace"]) == without(udds.summary, ["trace"])


def test_a_vehicle_from_a_file_or_an_edited_dict_equals_the_cli_with_it(cli, tmp_path):
    builtin = phevlab.Vehicle.builtin()
    d = builtin.to_dict()
    assert (d["body"]["mass"]["value"], d["body"]["mass"]["unit"]) == (2599.0, "kg")
    cli.run("vehicle", "export", "--out", str(tmp_path / "v"))
    from_file = phevlab.Vehicle.from_file(str(tmp_path / "v" / "vehicle.yaml"))
    assert phevlab.simulate("udds", soc0=0.5, vehicle=from_file).summary == phevlab.simulate("udds", soc0=0.5).summary
    # Change a parameter in Python, simulate again: the command line's --mass-kg.
    d["body"]["mass"]["value"] = 2900.0
    heavier = phevlab.Vehicle.from_dict(d)
    want = cli.json("simulate", "--cycle", "hwfet", "--soc0", "0.3", "--mass-kg", "2900", "--json")
    got = phevlab.simulate("hwfet", soc0=0.3, vehicle=heavier).summary
    assert without(got, ["vehicle"]) == without(want, ["vehicle"])
    assert phevlab.simulate("hwfet", soc0=0.3, vehicle=builtin.with_mass_kg(2900)).summary == want


def test_solve_equals_the_cli_summary_and_plan(cli, tmp_path):
    plan = tmp_path / "plan.csv"
    want = cli.json(
        "solve", "--route", ROUTE19, "--gamma", "0.4", "--soc0", "0.35", "--json", "--out", str(plan)
    )
    got = phevlab.solve(ROOT / ROUTE19, gamma=0.4, soc0=0.35)
    assert without(got.summary, SOLVE_TIMES) == without(want, SOLVE_TIMES)
    assert (got.cost, got.backward_value, got.certified_gap) == (
        want["cost"], want["backward_value"], want["certified_gap"]
    )
    check_columns(got.plan, plan.read_text(), text_columns=("mode",))
    assert list(got.to_pandas().columns) == list(csv_columns(plan.read_text()))


def test_solve_with_settings_and_a_gap_check_equals_the_cli(cli, tmp_path):
    grid = ROOT / "campaigns/grids/thesis.yaml"
    route = phevlab.Route.from_file(str(ROOT / SHORT_URBAN))
    want = cli.json(
        "solve", "--route", SHORT_URBAN, "--gamma", "0.7", "--soc0", "0.6", "--grid", str(grid),
        "--soc-terminal", "0.3", "--fuel-norm-gps", "1.5", "--aux-w", "900", "--refine", "1",
        "--check-gap", "2", "--json",
    )
    got = phevlab.solve(
        route, gamma=0.7, soc0=0.6, grid=grid, soc_terminal=0.3, fuel_norm_gps=1.5, aux_w=900,
        refine=1, check_gap=2,
    )
    assert without(got.summary, SOLVE_TIMES) == without(want, SOLVE_TIMES)
    assert got.summary["check_gap"] is not None


def test_pareto_equals_the_cli(cli):
    want = cli.json(
        "pareto", "--route", SHORT_URBAN, "--soc0", "0.7,0.3", "--gammas", "0.1,0.5,0.9", "--json"
    )
    got = phevlab.pareto(ROOT / SHORT_URBAN, soc0=[0.7, 0.3], gammas=[0.1, 0.5, 0.9])
    assert got.report == want
    frame = got.to_pandas()
    assert len(frame) == 6 and list(frame["gamma"]) == [0.1, 0.5, 0.9] * 2


def test_run_campaign_writes_the_cli_in_process_files_byte_for_byte(cli, tmp_path):
    cli.run("run", QUICK, "--in-process", "--out", str(tmp_path / "cli"))
    got = phevlab.run_campaign(ROOT / QUICK, out=tmp_path / "py", progress=True)
    want = {
        str(p.relative_to(tmp_path / "cli")): p.read_bytes()
        for p in (tmp_path / "cli").rglob("*")
        if p.is_file()
    }
    assert set(got.files) == set(want)
    for name, data in want.items():
        assert got.files[name] == data, name
        assert (tmp_path / "py" / name).read_bytes() == data, name
    variations = got.variations()
    assert {"frequency", "mode", "mpge"} <= set(variations.columns)
    assert got.summary_dict() == json.loads(want["summary.json"])
    assert len(got.summary()) == len(got.summary_dict()["cells"])
    assert got.figure(got.figures()[0]).startswith("<svg")


def test_the_client_gets_the_in_process_files_from_a_coordinator_and_its_worker(cli, tmp_path):
    serve = subprocess.Popen(
        [str(cli.path), "serve", "--db", str(tmp_path / "queue.sqlite"), "--listen", "127.0.0.1:0"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )
    work = None
    try:
        line = serve.stdout.readline()
        url = line.split("listening on ")[1].split()[0]
        work = subprocess.Popen(
            [str(cli.path), "work", "--coordinator", url, "--threads", "2"],
            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        client = phevlab.Client(url)
        campaign_id = client.submit(ROOT / QUICK)
        status = client.wait(progress=True, poll_s=0.25, timeout_s=600)
        assert status["state"] == "done" and campaign_id == client.campaign_id
        local = phevlab.run_campaign(ROOT / QUICK)
        for name in client.files():
            assert client.file(name) == local.files[name], name
        assert client.variations().equals(local.variations())
        assert client.regions().equals(local.regions())
        assert client.summary().equals(local.summary())
        name = local.figures()[0]
        assert client.figure(name) == local.figure(name)
        assert client.figures() == local.figures()
        with pytest.raises(phevlab.ServiceError) as refused:
            client.figure("no-such-figure")
        assert refused.value.status == 404
    finally:
        for child in (work, serve):
            if child is not None:
                child.terminate()
                child.wait(timeout=30)


@pytest.fixture(scope="module")
def recordings(cli, tmp_path_factory):
    """Concealed-effect recordings (`phevlab scenarios`) and their manifest."""
    out = tmp_path_factory.mktemp("scenarios")
    cli.run(
        "scenarios", "--out", str(out), "--noise", "1", "--logger", "typical",
        "--case", "hidden_aux_load",
    )
    return out, json.loads((out / "manifest.json").read_text())


def test_diagnose_equals_the_cli_report(cli, recordings):
    out, manifest = recordings
    case = next(c for c in manifest["cases"] if c["case"] == "hidden_aux_load@noise1@typical")
    cal = [str(out / f) for f in case["calibrate"]]
    val = [str(out / f) for f in case["validate"]]
    want = cli.json("diagnose", "--calibrate", *cal, "--validate", *val, "--json")
    got = phevlab.diagnose(cal, val)
    assert without(got.report, ["elapsed_s"]) == without(want, ["elapsed_s"])
    text = cli.run("diagnose", "--calibrate", *cal, "--validate", *val).stdout
    timeless = lambda t: [line for line in t.splitlines() if not line.startswith("elapsed:")]
    assert timeless(got.text) == timeless(text)
    residuals = got.residuals
    assert set(residuals["role"]) == {"cal", "val"}
    assert {"r_current", "r_voltage", "r_soc", "r_fuel", "r_speed"} <= set(residuals.columns)
