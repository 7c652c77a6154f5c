#!/usr/bin/env python3
"""Run another phevlab build's `diagnose --json` over a scenario folder's manifest.

    scripts/diagnose_suite_with.py BIN DIR OUT

BIN is a phevlab binary (an older build, to compare against), DIR a folder written by
`phevlab scenarios --out DIR`, OUT the folder for `<case>.report.json`. Then
`phevlab scenarios --out DIR2 <same options> --score-reports OUT` scores those reports on the same
suite (it regenerates the same recordings from the seed). A recording BIN refuses is retried with
`--resample`; a case it still refuses is listed and left without a report (scoring then stops
and names it).
"""
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path


def stem(case: str) -> str:
    return case.replace("+", "-").replace("@", "-")


def run(bin_, d: Path, out: Path, c: dict):
    cmd = [bin_, "diagnose", "--json", "--calibrate", *[str(d / f) for f in c["calibrate"]]]
    if c.get("validate"):
        cmd += ["--validate", *[str(d / f) for f in c["validate"]]]
    if c.get("vehicle"):
        cmd += ["--vehicle", str(d / c["vehicle"])]
    for extra in ([], ["--resample"]):
        p = subprocess.run(cmd + extra, capture_output=True, text=True)
        if p.returncode == 0:
            (out / f"{stem(c['case'])}.report.json").write_text(p.stdout)
            return c["case"], "resampled" if extra else "ok"
    return c["case"], "refused: " + p.stderr.strip().splitlines()[-1]


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    bin_, d, out = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    out.mkdir(parents=True, exist_ok=True)
    cases = json.loads((d / "manifest.json").read_text())["cases"]
    with ThreadPoolExecutor(2) as ex:
        results = list(ex.map(lambda c: run(bin_, d, out, c), cases))
    for how in ("ok", "resampled"):
        print(f"{how}: {sum(1 for _, r in results if r == how)}")
    for case, r in results:
        if r.startswith("refused"):
            print(f"{case}: {r}")


if __name__ == "__main__":
    main()
