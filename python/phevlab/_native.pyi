"""Type stubs of phevlab._native, the Rust extension module (python/src). Use the functions of
the ``phevlab`` package; these are its native halves, which take and return plain data (JSON
text for summaries, numpy arrays for signals)."""

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt

__version__: str
DEFAULT_SOC_TERMINAL: float
DEFAULT_FUEL_NORM_GPS: float
DEFAULT_REFINEMENT: int
DEFAULT_MEMORY_MIB: int

class Vehicle:
    """A vehicle model (thesis ch. 2), read from a vehicle file into SI units and validated."""

    @staticmethod
    def builtin() -> Vehicle:
        """The built-in 2017 Chrysler Pacifica Hybrid reconstruction."""
    @staticmethod
    def from_file(path: str) -> Vehicle:
        """Reads and validates a vehicle file (YAML); CSV maps are read relative to its folder."""
    @staticmethod
    def from_dict(d: Dict[str, Any], base_dir: Optional[str] = None) -> Vehicle:
        """Builds a vehicle from the dict form of its file (``to_dict()``, perhaps edited),
        validated as a file is; CSV maps are read relative to ``base_dir`` (default ".")."""
    def to_dict(self) -> Dict[str, Any]:
        """The vehicle file as a dict: every parameter's ``value``, ``unit``, ``source`` and
        ``assumption``."""
    def with_mass_kg(self, mass_kg: float) -> Vehicle:
        """The same vehicle at another test mass, kg, in [300, 20000]."""
    @property
    def name(self) -> str: ...
    @property
    def mass_kg(self) -> float:
        """Test mass, kg."""
    @property
    def soc_window(self) -> Tuple[float, float]:
        """(SoC_min of Eq. 2.25, SoC_max), fractions."""
    @property
    def aux_power_w(self) -> float:
        """Auxiliary electrical load P_aux of Eq. (2.5), W."""

class Route:
    """A distance-indexed route (speed limits, stops, optional grade), validated."""

    @staticmethod
    def from_file(path: str) -> Route:
        """Reads and validates a route file (.yaml or .csv)."""
    @property
    def name(self) -> str: ...
    @property
    def length_m(self) -> float:
        """Length, m."""

class _Client:
    def __init__(self, url: str, token: Optional[str] = None) -> None: ...
    def submit(self, spec_path: str) -> Tuple[str, int]: ...
    def status(self, id: int) -> str: ...
    def file_names(self, id: int) -> List[str]: ...
    def file(self, id: int, name: str) -> bytes: ...

def simulate(
    *,
    cycle: Optional[str] = None,
    speeds_mps: Optional[npt.NDArray[np.float64]] = None,
    cycle_step_s: float = 1.0,
    route: Optional[Route] = None,
    soc0: float,
    vehicle: Optional[Vehicle] = None,
    dt_s: float = 1.0,
    aux_w: Optional[float] = None,
    strategy: str = "cd-cs",
    driver: str = "normal",
) -> Tuple[str, Dict[str, np.ndarray]]:
    """(summary JSON, one array per signal)."""

def bench_simulate(
    *,
    cycle: Optional[str] = None,
    speeds_mps: Optional[npt.NDArray[np.float64]] = None,
    soc0: float,
    runs: int = 200,
) -> Tuple[float, float]:
    """(median, minimum) µs of the library call ``simulate`` makes, timed in Rust."""

def solve(
    route: Route,
    *,
    gamma: float,
    soc0: float,
    vehicle: Optional[Vehicle] = None,
    grid: Optional[str] = None,
    soc_terminal: float = ...,
    fuel_norm_gps: float = ...,
    aux_w: Optional[float] = None,
    refine: int = ...,
    check_gap: int = 0,
    memory_mib: int = ...,
) -> Tuple[str, Dict[str, np.ndarray], List[str]]:
    """(summary JSON, one array per numeric column of the plan, each node's mode)."""

def pareto(
    route: Route,
    *,
    soc0: Sequence[float],
    gammas: Optional[Sequence[float]] = None,
    vehicle: Optional[Vehicle] = None,
    grid: Optional[str] = None,
    soc_terminal: float = ...,
    fuel_norm_gps: float = ...,
    aux_w: Optional[float] = None,
) -> str:
    """The report's JSON."""

def run_campaign(
    spec_path: str,
    *,
    workers: Optional[int] = None,
    out: Optional[str] = None,
    progress: Optional[Callable[[int, int], None]] = None,
) -> List[Tuple[str, bytes]]:
    """Every output file as (relative path, bytes)."""

def diagnose(
    calibrate: Sequence[str],
    *,
    validate: Sequence[str] = ...,
    vehicle: Optional[Vehicle] = None,
    resample: bool = False,
) -> Tuple[str, str, str, List[str]]:
    """(report JSON, report text, residuals CSV, warnings)."""
