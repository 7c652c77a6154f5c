"""Result objects: what the library computed, as numpy arrays and plain dicts, with pandas
views built on request (pandas is imported only then).

Every number in a ``summary`` is the one ``phevlab ... --json`` prints for the same input (the
same f64: both come from the same library call and the same JSON serialiser).
"""

from __future__ import annotations

import io
import json
from typing import TYPE_CHECKING, Any, Dict, List, Mapping, Optional

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import pandas


def _pandas():
    try:
        import pandas
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("this needs pandas: pip install pandas") from e
    return pandas


def _read_csv(source: "io.IOBase") -> "pandas.DataFrame":
    """A CSV the library wrote, every float parsed back to the f64 written (pandas 3 does so by
    default; earlier versions need ``float_precision="round_trip"``)."""
    pandas = _pandas()
    if int(pandas.__version__.split(".")[0]) >= 3:
        return pandas.read_csv(source)
    return pandas.read_csv(source, float_precision="round_trip")


class SimResult:
    """A forward simulation (``phevlab.simulate``).

    Attributes:
        summary: the run's totals, exactly ``phevlab simulate --json``'s object: ``fuel_g``
            (Eq. 2.34, g), ``battery_kwh`` (Eq. 2.36, kWh, positive when drawn from the pack),
            ``total_mj`` (Eq. 2.37, MJ), ``mpg`` (fuel only, miles per US gallon; None without
            fuel), ``mpge`` (fuel and battery, 33.705 kWh a gallon; None without energy),
            ``distance_m``, ``travel_time_s``, ``soc_initial``/``soc_final`` (fractions), ...
        series: one numpy array per signal and step, named with their units as in
            ``phevlab simulate --out``'s CSV: ``time_s``, ``speed_mps``, ``soc`` (fraction),
            ``battery_power_w``, ``engine_radps``, ``engine_torque_nm``, ``fuel_rate_gps``,
            ... and the bool arrays ``discharge_limited``, ``charge_limited``.
    """

    def __init__(self, summary: Dict[str, Any], series: Dict[str, np.ndarray]) -> None:
        self.summary = summary
        self.series = series

    @property
    def fuel_g(self) -> float:
        """Fuel burnt, g (Eq. 2.34)."""
        return self.summary["fuel_g"]

    @property
    def battery_kwh(self) -> float:
        """Net battery energy, kWh (Eq. 2.36), positive when drawn from the pack."""
        return self.summary["battery_kwh"]

    @property
    def total_mj(self) -> float:
        """Total energy, MJ (Eq. 2.37): fuel × LHV + battery energy."""
        return self.summary["total_mj"]

    @property
    def mpg(self) -> Optional[float]:
        """Fuel-only economy, miles per US gallon (battery energy not counted); None without fuel."""
        return self.summary["mpg"]

    @property
    def mpge(self) -> Optional[float]:
        """Miles per gallon equivalent (fuel and battery, 33.705 kWh a gallon); None without energy."""
        return self.summary["mpge"]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.series[name]

    def to_pandas(self) -> "pandas.DataFrame":
        """The series as a DataFrame, one row per step, indexed by ``time_s``."""
        return _pandas().DataFrame(self.series).set_index("time_s", drop=False)

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"SimResult({s['trace_kind']} {s['trace']!r}: {len(self.series['time_s'])} steps, "
            f"fuel {s['fuel_g']:.1f} g, battery {s['battery_kwh']:.3f} kWh, MPGe {s['mpge']})"
        )


class SolveResult:
    """A dynamic-programming optimum over a route (``phevlab.solve``).

    Attributes:
        summary: exactly ``phevlab solve --json``'s object (its three wall times aside):
            ``cost`` (J of Eq. 3.4 along the plan, s), ``backward_value`` (the backward pass's
            prediction, s), ``certified_gap`` (|J − backward value| / J), ``fuel_g``,
            ``battery_kwh``, ``total_mj``, ``travel_time_s``, ``soc_final``, ...
        plan: one numpy array per node of the plan, as ``phevlab solve --out plan.csv``:
            ``s_m``, ``v_mps``, ``soc``, ``a_mps2``, ``p_ice_w``, ``mode`` (``ev``/``hev``/
            ``end``), ``engine_speed_radps``, ``engine_torque_nm``, ``mga_*``, ``mgb_*``,
            ``fuel_gps``, ``p_batt_w``, ``dt_s``, ``brake_force_n``, ``stage_cost`` (s).
    """

    def __init__(self, summary: Dict[str, Any], plan: Dict[str, np.ndarray]) -> None:
        self.summary = summary
        self.plan = plan

    @property
    def cost(self) -> float:
        """J of Eq. (3.4) summed along the plan driven (the forward pass), s."""
        return self.summary["cost"]

    @property
    def backward_value(self) -> float:
        """What the backward pass predicted from the start, interpolated on the grid, s."""
        return self.summary["backward_value"]

    @property
    def certified_gap(self) -> float:
        """|J − backward value| / J: the optimality gap the solve certifies by itself."""
        return self.summary["certified_gap"]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.plan[name]

    def to_pandas(self) -> "pandas.DataFrame":
        """The plan as a DataFrame, one row per node (every 10 m on the thesis grid)."""
        return _pandas().DataFrame(self.plan)

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"SolveResult({s['route']!r}, γ {s['gamma']}: J {s['cost']:.3f} s, "
            f"fuel {s['fuel_g']:.1f} g, battery {s['battery_kwh']:.3f} kWh, "
            f"{s['travel_time_s']:.1f} s, gap {100 * s['certified_gap']:.3f} %)"
        )


class ParetoResult:
    """Pareto fronts of travel time against energy (``phevlab.pareto``).

    Attributes:
        report: exactly ``phevlab pareto --json``'s object: ``fronts`` (one per initial SoC,
            each with its ``points``), ``points`` (all of them), ``gammas``, ``aux_w`` (W),
            ``fuel_norm_gps`` (g/s), ``soc_terminal`` (fraction), ``route``.
    """

    def __init__(self, report: Dict[str, Any]) -> None:
        self.report = report

    @property
    def points(self) -> List[Dict[str, Any]]:
        """Every point: ``gamma``, ``soc0``, ``travel_time_s``, ``fuel_g``, ``battery_kwh``,
        ``total_mj`` (MJ), ``soc_final``, ``cost`` (s), ``engine_on_stages``."""
        return self.report["points"]

    def to_pandas(self) -> "pandas.DataFrame":
        """The points as a DataFrame, one row per (SoC0, γ)."""
        return _pandas().DataFrame(self.points)

    def __repr__(self) -> str:
        return f"ParetoResult({self.report['route']!r}: {len(self.points)} points)"


class _CampaignOutputs:
    """The outputs of a campaign, read from the files ``phevlab run`` writes (the same bytes
    whether the campaign ran in this process or on a coordinator)."""

    def _file(self, name: str) -> bytes:  # pragma: no cover - abstract
        raise NotImplementedError

    def _file_names(self) -> List[str]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _csv(self, name: str) -> "pandas.DataFrame":
        return _read_csv(io.BytesIO(self._file(name)))

    def figures(self) -> List[str]:
        """The figures' names (``fig5_6_mpge``, ...), for ``figure``."""
        return sorted(
            n[len("figures/") : -len(".svg")]
            for n in self._file_names()
            if n.startswith("figures/") and n.endswith(".svg")
        )

    def figure(self, name: str) -> str:
        """A figure of thesis ch. 4-5 as SVG text (``figures/<name>.svg``; a PNG of each is
        among the files too)."""
        return self._file(f"figures/{name}.svg").decode()

    def summary_dict(self) -> Dict[str, Any]:
        """``summary.json``: per charging frequency and mode, quantiles of MPGe, utility
        factor, energy (MJ), fuel (g), battery energy (kWh), with the campaign's work."""
        return json.loads(self._file("summary.json"))

    def summary(self) -> "pandas.DataFrame":
        """``summary.json``'s cells as a DataFrame, one row per (frequency, mode), each
        quantile its own column (``mpge.median``, ``utility_factor.max``, ...)."""
        return _pandas().json_normalize(self.summary_dict()["cells"])

    def variations(self) -> "pandas.DataFrame":
        """``variations.csv``: one row per charging variation and mode (``frequency``,
        ``mode``, ``energy_mj``, ``fuel_g``, ``battery_kwh``, ``mpge``, ``utility_factor``, ...)."""
        return self._csv("variations.csv")

    def regions(self) -> "pandas.DataFrame":
        """``regions.csv``: one row per region between charges (Tables A.1/A.2)."""
        return self._csv("regions.csv")

    def sample(self) -> "pandas.DataFrame":
        """``sample.csv``: Table 4.3's three-day sample, route by route (empty when the
        campaign does not ask for it)."""
        return self._csv("sample.csv")


class CampaignResult(_CampaignOutputs):
    """A campaign run in this process (``phevlab.run_campaign``).

    Attributes:
        files: every output file by relative path (``summary.json``, ``variations.csv``,
            ``regions.csv``, ``sample.csv``, ``figures/<name>.svg|png``), the bytes
            ``phevlab run --in-process`` writes.
    """

    def __init__(self, files: Mapping[str, bytes]) -> None:
        self.files = dict(files)

    def _file(self, name: str) -> bytes:
        return self.files[name]

    def _file_names(self) -> List[str]:
        return list(self.files)

    def __repr__(self) -> str:
        s = self.summary_dict()
        return f"CampaignResult({s['campaign']!r}: {s['variations']} variations, {len(self.files)} files)"


class DiagnosisResult:
    """A model-vs-recording diagnosis (``phevlab.diagnose``).

    Attributes:
        report: exactly ``phevlab diagnose --json``'s object (verdict, located component,
            named effects with parameters and intervals, before/after metrics, ...).
        text: the report as ``phevlab diagnose`` prints it.
    """

    def __init__(self, report: Dict[str, Any], text: str, residuals_csv: str) -> None:
        self.report = report
        self.text = text
        self._residuals_csv = residuals_csv

    @property
    def residuals(self) -> "pandas.DataFrame":
        """The component residuals of the model without terms, one row per sample of every
        recording (``role`` cal/val, ``t_s``, ``v_mps``, ``soc``, ``i_a``, ``v_batt_v``,
        ``p_batt_w``, ``temp_c``, ``r_current`` (A), ``r_voltage`` (V), ``r_soc``, ``r_fuel``
        (g/s), ``r_speed`` (m/s), ...)."""
        return _read_csv(io.StringIO(self._residuals_csv))

    def __repr__(self) -> str:
        return f"DiagnosisResult(verdict {self.report['verdict']!r})"
