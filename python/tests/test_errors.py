"""Bad inputs raise the right exception with the field path and the allowed range, carrying the
message the command line prints for the same input (the command line adds its own context
words, such as "reading the route:", before it)."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

import phevlab
from conftest import ROOT

ROUTE19 = str(ROOT / "campaigns/routes/route19.yaml")


def check(error, cls, field, allowed):
    assert type(error) is cls, f"{type(error).__name__}: {error}"
    assert (error.field, error.range) == (field, allowed), str(error)
    assert str(error) == error.message


def test_a_start_outside_the_battery_window_names_soc0_and_the_window(cli):
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.simulate("udds", soc0=0.1)
    check(e.value, phevlab.InvalidInput, "soc0", "[0.2583, 0.9500]")
    # The command line says `--soc0` where Python says `soc0`; the rest is the same words.
    assert cli.error("simulate", "--cycle", "udds", "--soc0", "0.1") == "--" + str(e.value)


def test_a_time_step_out_of_range_has_the_command_lines_range(cli):
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.simulate("udds", soc0=0.5, dt_s=5.0)
    check(e.value, phevlab.InvalidInput, "dt_s", "(0, 2] s")
    assert "allowed (0, 2] s" in cli.error("simulate", "--cycle", "udds", "--soc0", "0.5", "--dt-s", "5")


def test_a_negative_auxiliary_load_names_the_field_and_range(cli):
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.simulate("udds", soc0=0.5, aux_w=-6)
    check(e.value, phevlab.InvalidInput, "aux_power_w", "[0, 20000] W")
    assert str(e.value) in cli.error("simulate", "--cycle", "udds", "--soc0", "0.5", "--aux-w", "-6")
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.solve(ROUTE19, gamma=0.4, soc0=0.35, aux_w=-6)
    check(e.value, phevlab.InvalidInput, "aux_power_w", "[0, 20000] W")


def test_gamma_and_the_refinement_out_of_range_name_their_fields(cli):
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.solve(ROUTE19, gamma=1.5, soc0=0.35)
    check(e.value, phevlab.InvalidInput, "gamma", "[0, 1]")
    assert str(e.value) in cli.error("solve", "--route", ROUTE19, "--gamma", "1.5", "--soc0", "0.35")
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.pareto(ROUTE19, soc0=0.35, gammas=[0.4, -0.1])
    check(e.value, phevlab.InvalidInput, "gamma", "[0, 1]")
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.solve(ROUTE19, gamma=0.4, soc0=0.35, refine=101)
    check(e.value, phevlab.InvalidInput, "refine", "[0, 100] (times finer)")


def test_a_solve_start_outside_the_soc_window_names_soc0(cli):
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.solve(ROUTE19, gamma=0.4, soc0=0.2)
    check(e.value, phevlab.InvalidInput, "soc0", "[0.2583, 0.9000]")
    assert str(e.value) in cli.error("solve", "--route", ROUTE19, "--gamma", "0.4", "--soc0", "0.2")


def test_an_unknown_cycle_or_a_bad_speed_names_what_is_wrong(cli):
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.simulate("udds2", soc0=0.5)
    check(e.value, phevlab.InvalidInput, "cycle", None)
    assert str(e.value) in cli.error("simulate", "--cycle", "udds2", "--soc0", "0.5")
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.simulate(np.array([0.0, 3.0, -1.0, 2.0]), soc0=0.5)
    check(e.value, phevlab.InvalidInput, "speed_mps[2]", "[0, 100] m/s")
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.simulate(np.zeros((3, 2)), soc0=0.5)
    assert e.value.field == "cycle"
    with pytest.raises(phevlab.InvalidInput):
        phevlab.simulate("udds", soc0=0.5, strategy="greedy")


def test_a_vehicle_parameter_out_of_range_names_its_path_and_range(cli, tmp_path):
    d = phevlab.Vehicle.builtin().to_dict()
    d["body"]["mass"]["value"] = 3.0
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.Vehicle.from_dict(d)
    check(e.value, phevlab.InvalidInput, "body.mass", "[300, 20000] kg")
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.Vehicle.builtin().with_mass_kg(50)
    check(e.value, phevlab.InvalidInput, "body.mass", "[300, 20000] kg")
    assert e.value.range in cli.error("simulate", "--cycle", "udds", "--soc0", "0.5", "--mass-kg", "50")
    d = phevlab.Vehicle.builtin().to_dict()
    d["body"]["masss"] = d["body"].pop("mass")
    with pytest.raises(phevlab.ParseError) as e:
        phevlab.Vehicle.from_dict(d)
    assert "masss" in str(e.value)


def test_missing_and_malformed_files_are_file_and_parse_errors(cli, tmp_path):
    with pytest.raises(phevlab.FileError) as e:
        phevlab.Route.from_file(str(tmp_path / "nowhere.yaml"))
    assert isinstance(e.value, OSError)
    assert str(e.value) in cli.error("solve", "--route", str(tmp_path / "nowhere.yaml"), "--gamma", "0.4", "--soc0", "0.35")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nlength_m: [1\n")
    with pytest.raises(phevlab.ParseError) as e:
        phevlab.Route.from_file(str(bad))
    assert str(e.value) in cli.error("solve", "--route", str(bad), "--gamma", "0.4", "--soc0", "0.35")


def test_a_campaign_field_out_of_range_names_its_path_and_range(cli, tmp_path):
    spec = (ROOT / "campaigns/quick.yaml").read_text().replace("gamma: 0.3", "gamma: 3")
    path = tmp_path / "bad.yaml"
    path.write_text(spec)
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.run_campaign(path)
    check(e.value, phevlab.InvalidInput, "gamma", "[0, 1]")
    assert str(e.value) in cli.error("run", str(path), "--in-process", "--out", str(tmp_path / "o"))
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.Client("http://127.0.0.1:9").submit(path)
    assert e.value.field == "gamma"


def test_an_unreachable_coordinator_is_a_service_error_without_status():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    client = phevlab.Client(f"http://127.0.0.1:{port}")
    with pytest.raises(phevlab.ServiceError) as e:
        client.status(1)
    assert e.value.status is None and "unreachable" in str(e.value)
    with pytest.raises(phevlab.InvalidInput):
        client.wait()


def test_a_held_out_recording_that_is_also_a_calibration_one_is_refused(cli, tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t_s\n0\n")
    with pytest.raises(phevlab.InvalidInput) as e:
        phevlab.diagnose([path], [path])
    assert e.value.field == "validate"
    assert str(e.value) == cli.error("diagnose", "--calibrate", str(path), "--validate", str(path))


def test_the_gil_is_released_while_the_solver_runs():
    """This thread keeps running Python while a solve runs in another: with the GIL held, it
    could not run at all between the solve's start and its end."""
    times = {}
    started = threading.Event()

    def work():
        times["start"] = time.perf_counter()
        started.set()
        phevlab.solve(ROUTE19, gamma=0.4, soc0=0.35, refine=1)
        times["end"] = time.perf_counter()

    thread = threading.Thread(target=work)
    thread.start()
    started.wait()
    first = last = None
    while "end" not in times:
        last = time.perf_counter()
        if first is None:
            first = last
    thread.join()
    solve_s = times["end"] - times["start"]
    ran_s = 0.0 if first is None else last - first
    assert ran_s > 0.5 * solve_s, (ran_s, solve_s)
