"""phevlab from Python: the PHEV simulator, the speed and power-split optimiser, charging
campaigns and model-vs-recording diagnosis of the ``phevlab`` command line, with numpy arrays
and pandas DataFrames out.

Everything runs in the same Rust library the command line calls (``phevlab._native``), with
the GIL released, so the numbers are the command line's to the last digit::

    import phevlab
    run = phevlab.simulate("udds", soc0=0.9)           # SimResult: .summary, .series, .to_pandas()
    plan = phevlab.solve("campaigns/routes/route19.yaml", gamma=0.4, soc0=0.35)
    front = phevlab.pareto("campaigns/routes/route19.yaml", soc0=0.35, gammas=[0.1, 0.4, 0.7])
    week = phevlab.run_campaign("campaigns/quick.yaml")  # CampaignResult: .variations(), ...

Units are SI and named in every field (``_m``, ``_s``, ``_mps``, ``_w``, ``_nm``, ``_radps``,
``_g``); reports add kWh, MJ, mpg and MPGe where the name says so. SoC is a fraction (0.35 for
35 %).
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

import numpy as np

from . import _native
from ._native import Route, Vehicle
from ._results import (
    CampaignResult,
    DiagnosisResult,
    ParetoResult,
    SimResult,
    SolveResult,
    _CampaignOutputs,
)
from .errors import (
    FileError,
    InfeasibleError,
    InvalidInput,
    ParseError,
    PhevlabError,
    ServiceError,
)

__version__: str = _native.__version__

__all__ = [
    "Vehicle",
    "Route",
    "simulate",
    "solve",
    "pareto",
    "run_campaign",
    "Client",
    "diagnose",
    "SimResult",
    "SolveResult",
    "ParetoResult",
    "CampaignResult",
    "DiagnosisResult",
    "PhevlabError",
    "InvalidInput",
    "ParseError",
    "FileError",
    "InfeasibleError",
    "ServiceError",
]

PathLike = Union[str, "os.PathLike[str]"]

#: The library's defaults (those of ``phevlab solve``): SoC_T of Eq. (3.6), a fraction;
#: ṁ_norm of Eq. (3.4), g/s; the band refinement; the cost-to-go memory, MiB.
DEFAULT_SOC_TERMINAL: float = _native.DEFAULT_SOC_TERMINAL
DEFAULT_FUEL_NORM_GPS: float = _native.DEFAULT_FUEL_NORM_GPS
DEFAULT_REFINEMENT: int = _native.DEFAULT_REFINEMENT
DEFAULT_MEMORY_MIB: int = _native.DEFAULT_MEMORY_MIB


def _route(route: Union[PathLike, Route]) -> Route:
    if isinstance(route, Route):
        return route
    return Route.from_file(os.fspath(route))


def simulate(
    cycle: Union[str, "os.PathLike[str]", Sequence[float], np.ndarray, None] = None,
    *,
    soc0: float,
    route: Union[PathLike, Route, None] = None,
    vehicle: Optional[Vehicle] = None,
    dt_s: float = 1.0,
    cycle_step_s: float = 1.0,
    aux_w: Optional[float] = None,
    strategy: str = "cd-cs",
    driver: str = "normal",
) -> SimResult:
    """Drives a cycle (or a route) through the forward simulator with the CD-CS controller, as
    ``phevlab simulate`` does.

    Args:
        cycle: a built-in cycle (``"udds"``, ``"hwfet"``, ``"us06"``, ``"ftp75"``, ``"mct"``),
            a CSV path (``time_s,speed_mps[,grade_rad]`` or EPA's ``cycSecs,cycMps``), or an
            array of speeds in m/s sampled every ``cycle_step_s`` seconds from 0 s.
        soc0: initial state of charge, a fraction within the battery's window
            ``vehicle.soc_window`` ([0.2583, 0.95] for the built-in van).
        route: instead of a cycle, a route file or ``Route``, driven by the IDM route driver.
        vehicle: default ``Vehicle.builtin()``.
        dt_s: simulator time step, s, in (0, 2].
        cycle_step_s: spacing of an array ``cycle``, s.
        aux_w: auxiliary electrical load P_aux, W, in [0, 20000] (default: the vehicle's).
        strategy: ``"cd-cs"`` (charge depleting, then sustaining) or ``"electric-only"``.
        driver: route driver style: ``"aggressive"``, ``"normal"``, ``"relaxed"``.

    Returns:
        SimResult: ``.summary`` (fuel g, battery kWh, total MJ, mpg, MPGe, ...), ``.series``
        (numpy arrays per step) and ``.to_pandas()``.
    """
    kwargs: Dict[str, Any] = dict(
        soc0=soc0,
        vehicle=vehicle,
        dt_s=dt_s,
        aux_w=aux_w,
        strategy=strategy,
        driver=driver,
    )
    if route is not None:
        if cycle is not None:
            raise InvalidInput("give a cycle or a route, not both", field="cycle")
        kwargs["route"] = _route(route)
    elif isinstance(cycle, (str, os.PathLike)):
        kwargs["cycle"] = os.fspath(cycle)
    elif cycle is None:
        raise InvalidInput(
            "give a cycle (a name, a CSV path or an array of speeds in m/s) or a route",
            field="cycle",
        )
    else:
        speeds = np.ascontiguousarray(cycle, dtype=np.float64)
        if speeds.ndim != 1:
            raise InvalidInput(
                f"an array cycle holds speeds in m/s, one per {cycle_step_s} s: a 1-D array, not shape {speeds.shape}",
                field="cycle",
            )
        kwargs["speeds_mps"] = speeds
        kwargs["cycle_step_s"] = cycle_step_s
    summary, series = _native.simulate(**kwargs)
    return SimResult(json.loads(summary), series)


def solve(
    route: Union[PathLike, Route],
    *,
    gamma: float,
    soc0: float,
    vehicle: Optional[Vehicle] = None,
    grid: Optional[PathLike] = None,
    soc_terminal: float = DEFAULT_SOC_TERMINAL,
    fuel_norm_gps: float = DEFAULT_FUEL_NORM_GPS,
    aux_w: Optional[float] = None,
    refine: int = DEFAULT_REFINEMENT,
    check_gap: int = 0,
    memory_mib: int = DEFAULT_MEMORY_MIB,
) -> SolveResult:
    """Co-optimises speed and power split over a route by dynamic programming (thesis ch. 3),
    as ``phevlab solve`` does.

    Args:
        route: a route file (.yaml or .csv) or a ``Route``.
        gamma: γ of Eq. (3.4), in [0, 1]: 0 weighs only travel time, 1 only energy.
        soc0: initial SoC, a fraction within the battery's window and the SoC grid.
        vehicle: default ``Vehicle.builtin()``.
        grid: a grid file (default: the thesis grid, campaigns/grids/thesis.yaml).
        soc_terminal: SoC_T of Eq. (3.6), the least final SoC, a fraction.
        fuel_norm_gps: ṁ_norm of Eq. (3.4), g/s, in (0, 100].
        aux_w: P_aux, W, in [0, 20000] (default: the vehicle's).
        refine: re-solve on a SoC grid this many times finer over the band the plan uses and
            keep that plan when cheaper (1 = off), in [0, 100].
        check_gap: also solve on a SoC grid this many times finer and report the plan's excess
            over that optimum in ``summary["check_gap"]`` (0 = off).
        memory_mib: memory for the stored cost-to-go tables, MiB.

    Returns:
        SolveResult: ``.cost`` (J, s), ``.backward_value`` (s), ``.certified_gap``,
        ``.summary`` (fuel g, battery kWh, travel time s, ...), ``.plan`` (numpy arrays per
        node) and ``.to_pandas()``.
    """
    summary, columns, modes = _native.solve(
        _route(route),
        gamma=gamma,
        soc0=soc0,
        vehicle=vehicle,
        grid=None if grid is None else os.fspath(grid),
        soc_terminal=soc_terminal,
        fuel_norm_gps=fuel_norm_gps,
        aux_w=aux_w,
        refine=refine,
        check_gap=check_gap,
        memory_mib=memory_mib,
    )
    plan: Dict[str, np.ndarray] = {}
    for name, values in columns.items():
        plan[name] = values
        if name == "p_ice_w":
            plan["mode"] = np.array(modes)
    return SolveResult(json.loads(summary), plan)


def pareto(
    route: Union[PathLike, Route],
    *,
    soc0: Union[float, Sequence[float]],
    gammas: Optional[Sequence[float]] = None,
    vehicle: Optional[Vehicle] = None,
    grid: Optional[PathLike] = None,
    soc_terminal: float = DEFAULT_SOC_TERMINAL,
    fuel_norm_gps: float = DEFAULT_FUEL_NORM_GPS,
    aux_w: Optional[float] = None,
) -> ParetoResult:
    """Pareto fronts of travel time against energy over γ (Figs. 3.7/3.12/3.17), one per
    initial SoC, as ``phevlab pareto`` solves them.

    Args:
        route: a route file or a ``Route``.
        soc0: one initial SoC or several (fractions); one front each.
        gammas: γ's of Eq. (3.4), each in [0, 1] (default 0.1, 0.2, ..., 0.9).
        vehicle, grid, soc_terminal, fuel_norm_gps, aux_w: as for ``solve``.

    Returns:
        ParetoResult: ``.report`` (``phevlab pareto --json``'s object), ``.points`` and
        ``.to_pandas()`` (travel_time_s, fuel_g, battery_kwh, total_mj, ... per point).
    """
    soc0s = [float(soc0)] if np.ndim(soc0) == 0 else [float(s) for s in soc0]  # type: ignore[union-attr]
    report = _native.pareto(
        _route(route),
        soc0=soc0s,
        gammas=None if gammas is None else [float(g) for g in gammas],
        vehicle=vehicle,
        grid=None if grid is None else os.fspath(grid),
        soc_terminal=soc_terminal,
        fuel_norm_gps=fuel_norm_gps,
        aux_w=aux_w,
    )
    return ParetoResult(json.loads(report))


def _progress_bar(total: int, description: str) -> Callable[[int], None]:
    """A tqdm bar (notebook-aware) when tqdm is installed, else a line on standard error at
    most every 5 s; returns the function that moves it to `done`."""
    try:
        with warnings.catch_warnings():
            # Without ipywidgets, tqdm.auto falls back to the text bar and says so each time.
            warnings.simplefilter("ignore")
            from tqdm.auto import tqdm
    except ImportError:
        state = {"last": 0.0}
        started = time.monotonic()

        def plain(done: int) -> None:
            now = time.monotonic()
            if done >= total or now - state["last"] >= 5.0:
                state["last"] = now
                print(
                    f"{description}: {100.0 * done / max(total, 1):5.1f} % done, {now - started:.0f} s elapsed",
                    file=sys.stderr,
                )

        return plain
    bar = tqdm(total=total, desc=description, unit="stage")

    def move(done: int) -> None:
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return move


def run_campaign(
    spec_path: PathLike,
    *,
    workers: Optional[int] = None,
    out: Optional[PathLike] = None,
    progress: bool = False,
) -> CampaignResult:
    """Runs a charging campaign (thesis ch. 4-5) in this process, as
    ``phevlab run --in-process`` does, byte for byte.

    Args:
        spec_path: the campaign spec (YAML), e.g. ``campaigns/quick.yaml``.
        workers: jobs run at once (default 2; each job also uses every core inside).
        out: also write the outputs to this folder (summary.json, variations.csv,
            regions.csv, sample.csv, figures/).
        progress: show progress by work (DP stages): a tqdm bar if tqdm is installed.

    Returns:
        CampaignResult: ``.summary()``, ``.variations()``, ``.regions()``, ``.sample()`` as
        DataFrames, ``.summary_dict()``, ``.figure(name)`` (SVG text), ``.files`` (bytes).
    """
    callback = None
    if progress:
        state: Dict[str, Any] = {}

        def callback(done: int, total: int) -> None:
            if "bar" not in state:
                state["bar"] = _progress_bar(total, os.path.basename(os.fspath(spec_path)))
            state["bar"](done)

    files = _native.run_campaign(
        os.fspath(spec_path),
        workers=workers,
        out=None if out is None else os.fspath(out),
        progress=callback,
    )
    return CampaignResult(dict(files))


class Client(_CampaignOutputs):
    """A coordinator's REST API (``phevlab serve``, or the service ``phevlab run`` embeds).

    ``submit`` sends a campaign with every file it names (the coordinator and its workers read
    nothing from your disk); ``wait`` follows it; the outputs then come as DataFrames
    (``summary()``, ``variations()``, ``regions()``, ``sample()``) and SVG text
    (``figure(name)``), read from the files the coordinator serves for the last campaign
    submitted::

        c = phevlab.Client("http://127.0.0.1:8080", token)
        c.submit("campaigns/quick.yaml")
        c.wait(progress=True)
        c.variations()
    """

    def __init__(self, url: str, token: Optional[str] = None) -> None:
        """``url``: the coordinator's, e.g. ``http://127.0.0.1:8080``; ``token``: its submit
        token (None where it runs without tokens, on loopback)."""
        self._native = _native._Client(url, token)
        self.url = url
        #: The campaign the last ``submit`` created (or resumed); the default of every call.
        self.campaign_id: Optional[int] = None

    def submit(self, spec_path: PathLike) -> int:
        """Submits the campaign in ``spec_path`` with every file it names (validated here
        first, as the coordinator will); returns its id. An identical submission resumes the
        campaign the coordinator already holds."""
        created, _files_sent = self._native.submit(os.fspath(spec_path))
        answer = json.loads(created)
        self.campaign_id = int(answer["id"])
        return self.campaign_id

    def _id(self, campaign_id: Optional[int]) -> int:
        if campaign_id is not None:
            return campaign_id
        if self.campaign_id is None:
            raise InvalidInput("no campaign: submit one first or give campaign_id", field="campaign_id")
        return self.campaign_id

    def status(self, campaign_id: Optional[int] = None) -> Dict[str, Any]:
        """The campaign's status: ``state`` (queued, running, done, failed, cancelled),
        ``jobs`` counts, ``work`` done and total (DP stage equivalents), ``eta_s``,
        ``elapsed_s``, ``failures``."""
        return json.loads(self._native.status(self._id(campaign_id)))

    def wait(
        self,
        campaign_id: Optional[int] = None,
        *,
        progress: bool = True,
        poll_s: float = 0.5,
        timeout_s: Optional[float] = None,
    ) -> Dict[str, Any]:
        """Polls until nothing is queued or running and returns the last status; raises
        ``PhevlabError`` naming every failed job if the campaign did not end ``done``.

        Args:
            progress: a bar by work done (tqdm when installed, else a line every 5 s).
            poll_s: seconds between polls.
            timeout_s: give up (``PhevlabError``) after this long; None waits for ever.
        """
        cid = self._id(campaign_id)
        started = time.monotonic()
        bar = None
        while True:
            status = self.status(cid)
            if progress:
                if bar is None:
                    bar = _progress_bar(int(status["work"]["total"]), f"campaign {cid}")
                bar(int(status["work"]["done"]))
            if status["state"] not in ("queued", "running"):
                break
            if timeout_s is not None and time.monotonic() - started > timeout_s:
                raise PhevlabError(f"campaign {cid} still {status['state']} after {timeout_s} s")
            time.sleep(poll_s)
        if status["state"] != "done":
            lines = [f"campaign {cid} ended {status['state']}"]
            lines += [
                f"  job {f['job_id']} ({f['key']}) failed after {f['attempts']} attempt(s): {f['error']}"
                for f in status["failures"]
            ]
            raise PhevlabError("\n".join(lines))
        return status

    def files(self, campaign_id: Optional[int] = None) -> List[str]:
        """The names of the finished campaign's output files."""
        return list(self._native.file_names(self._id(campaign_id)))

    def _file(self, name: str) -> bytes:
        return bytes(self._native.file(self._id(None), name))

    def _file_names(self) -> List[str]:
        return self.files()

    def file(self, name: str, campaign_id: Optional[int] = None) -> bytes:
        """One output file, the bytes ``phevlab run`` writes."""
        return bytes(self._native.file(self._id(campaign_id), name))

    def __repr__(self) -> str:
        return f"Client({self.url!r}, campaign_id={self.campaign_id})"


def diagnose(
    calibrate: Union[PathLike, Sequence[PathLike]],
    validate: Union[PathLike, Sequence[PathLike], None] = None,
    *,
    vehicle: Optional[Vehicle] = None,
    resample: bool = False,
) -> DiagnosisResult:
    """Replays recordings through the model, locates the mismatch and names the missing physics
    from 14 candidate terms (each accepted only if it improves the held-out recordings), as
    ``phevlab diagnose`` does.

    Args:
        calibrate: recording CSVs the terms are fitted on (see the README for the columns).
        validate: held-out recordings (default: the last calibration recording, or a single
            one's second half).
        vehicle: the model (default ``Vehicle.builtin()``).
        resample: interpolate recordings with gaps or uneven steps onto a uniform grid.

    Returns:
        DiagnosisResult: ``.report`` (``phevlab diagnose --json``'s dict), ``.text``,
        ``.residuals`` (DataFrame).
    """

    def paths(p: Union[PathLike, Sequence[PathLike], None]) -> List[str]:
        if p is None:
            return []
        if isinstance(p, (str, os.PathLike)):
            return [os.fspath(p)]
        return [os.fspath(x) for x in p]

    report, text, residuals, notes = _native.diagnose(
        paths(calibrate), validate=paths(validate), vehicle=vehicle, resample=resample
    )
    for note in notes:
        warnings.warn(note, stacklevel=2)
    return DiagnosisResult(json.loads(report), text, residuals)
