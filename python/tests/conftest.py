"""Shared fixtures: the repository's root, the release ``phevlab`` binary built from the same
tree (``PHEVLAB_BIN``, or ``<target>/release/phevlab``), and ``note`` for lines that must show
in the default output (timings, skips' reasons): pytest captures every file descriptor, so they
are gathered and printed in the terminal summary."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any, Dict, List

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _binary() -> Path:
    explicit = os.environ.get("PHEVLAB_BIN")
    if explicit:
        return Path(explicit)
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "release" / "phevlab"


NOTES: List[str] = []


def note(line: str) -> None:
    """A line for the default output (as the Rust tests' SKIP lines), printed at the end."""
    NOTES.append(line)


def pytest_terminal_summary(terminalreporter) -> None:
    if NOTES:
        terminalreporter.section("timings and skips")
        for line in NOTES:
            terminalreporter.write_line(line)


class Cli:
    """The command line, run as a child process from the repository's root."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def run(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        done = subprocess.run(
            [str(self.path), *args], cwd=ROOT, capture_output=True, text=True, timeout=600
        )
        if check and done.returncode != 0:
            raise AssertionError(f"phevlab {' '.join(args)} failed: {done.stderr}")
        return done

    def json(self, *args: str) -> Dict[str, Any]:
        return json.loads(self.run(*args).stdout)

    def error(self, *args: str) -> str:
        """The message of a refused command (standard error without `error: `)."""
        done = self.run(*args, check=False)
        assert done.returncode != 0, f"phevlab {' '.join(args)} should fail"
        return done.stderr.strip().removeprefix("error: ")


@pytest.fixture(scope="session")
def cli() -> Cli:
    path = _binary()
    if not path.is_file():
        reason = f"{path} not found: build it with `cargo build --release -p phevlab` (or set PHEVLAB_BIN)"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        note(f"SKIP: the command-line comparisons: {reason}")
        pytest.skip(reason)
    return Cli(path)


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


def without(d: Dict[str, Any], keys: List[str]) -> Dict[str, Any]:
    """`d` less the keys that are wall times (they differ between any two runs)."""
    return {k: v for k, v in d.items() if k not in keys}
