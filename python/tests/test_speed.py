"""Timings, printed and never asserted (a timed assertion does not belong in a test): the
binding's per-call overhead against the Rust library (the same call timed in Rust, in this
process) and against the command line (a child process per call), and FASTSim beside phevlab on
the same cycle in one process. Each prints a `TIMING:` line past pytest's capture."""

from __future__ import annotations

import statistics
import subprocess
import time

import numpy as np
import pytest

import phevlab
from phevlab import _native
from conftest import ROOT, note


def median_us(f, runs: int) -> float:
    for _ in range(max(runs // 10, 1)):
        f()
    samples = []
    for _ in range(runs):
        started = time.perf_counter()
        f()
        samples.append((time.perf_counter() - started) * 1e6)
    return statistics.median(samples)


def test_the_bindings_per_call_overhead_against_the_library_and_the_cli(cli):
    tiny = np.array([0.0, 1.0, 0.0])
    for label, call, rust, args, runs in [
        (
            "3-sample cycle (2 steps)",
            lambda: phevlab.simulate(tiny, soc0=0.5),
            lambda: _native.bench_simulate(speeds_mps=tiny, soc0=0.5, runs=2000),
            ["simulate", "--cycle", str(ROOT / "python/tests/data/tiny.csv"), "--soc0", "0.5", "--json"],
            2000,
        ),
        (
            "modified MCT (2,149 steps)",
            lambda: phevlab.simulate("mct", soc0=0.5),
            lambda: _native.bench_simulate(cycle="mct", soc0=0.5, runs=200),
            ["simulate", "--cycle", "mct", "--soc0", "0.5", "--json"],
            200,
        ),
    ]:
        python_us = median_us(call, runs)
        rust_us, _ = rust()
        cli_us = median_us(lambda: cli.run(*args), 20)
        note(
            f"TIMING: simulate {label}: binding {python_us:.1f} µs/call, the same library call "
            f"timed in Rust {rust_us:.1f} µs (binding overhead {python_us - rust_us:.1f} µs), "
            f"command line as a child process {cli_us:.0f} µs (overhead {cli_us - rust_us:.0f} µs)"
        )
    bench = cli.json("bench", "sim", "--runs", "200", "--json")
    note(
        f"TIMING: phevlab bench sim (modified MCT, one reused simulator): "
        f"{bench['closed_loop_us_per_run']:.1f} µs/run"
    )


def test_fastsim_beside_phevlab_on_udds_in_one_process():
    try:
        import fastsim
    except ImportError:
        note("SKIP: FASTSim side-by-side: fastsim is not installed (pip install fastsim)")
        pytest.skip("fastsim is not installed")
    runs = 20
    # FASTSim 3's Pacifica is the conventional 2026 Pacifica Select (no hybrid Pacifica ships
    # with it); phevlab's is the 2017 Pacifica Hybrid, here charge sustaining from SoC_min so
    # that both burn fuel over the whole cycle.
    vehicle = fastsim.Vehicle.from_resource("2026_Chrysler_Pacifica_Select.yaml")
    cycle = fastsim.Cycle.from_resource("udds.csv")

    def fastsim_run():
        sd = fastsim.SimDrive(vehicle, cycle)
        sd.run()
        return sd

    sd = fastsim_run()
    state = sd.to_dict()["veh"]
    fuel_j = state["pt_type"]["Conv"]["fc"]["state"]["energy_fuel_joules"]
    miles = state["state"]["dist_meters"] / 1609.344
    fastsim_mpg = miles / (fuel_j / 1e3 / 3600.0 / 33.7)  # FASTSim's 33.7 kWh a gallon
    soc_min = phevlab.Vehicle.builtin().soc_window[0]
    ours = phevlab.simulate("udds", soc0=soc_min)
    fastsim_ms = median_us(fastsim_run, runs) / 1e3
    phevlab_ms = median_us(lambda: phevlab.simulate("udds", soc0=soc_min), runs) / 1e3
    note(
        f"TIMING: UDDS ({len(ours.series['time_s'])} steps) in one process: phevlab "
        f"{phevlab_ms:.2f} ms/cycle (2017 Pacifica Hybrid, charge sustaining: "
        f"{ours.summary['mpg']:.1f} mpg fuel-only, {ours.summary['mpge']:.1f} MPGe), FASTSim "
        f"{fastsim.__version__} {fastsim_ms:.2f} ms/cycle (2026 Pacifica Select, conventional: "
        f"{fastsim_mpg:.1f} mpg); median of {runs}"
    )
    assert np.isfinite(fastsim_mpg) and ours.summary["mpg"] is not None
