#!/usr/bin/env python3
"""Makes the representative week of thesis Table 4.1 with SUMO (see README.md beside this file).

For each of the nine round trips: a seeded corridor network (plain XML nodes/edges turned into a
SUMO network by netconvert, with speed limits per road section, traffic lights and all-way stops
on the junctions, cross streets so that the lights have red phases). For each of the 36 route
occurrences: one SUMO run of one vehicle at its own departure time (so that each occurrence meets
its own red lights), then `phevlab route import-sumo` turns network + FCD into a route file.

Usage: campaigns/week/make_week.py [--phevlab target/release/phevlab] [--keep DIR]
Needs: sumo and netconvert (Debian package `sumo`, 1.15), python3. Deterministic for a given
SUMO version: every random choice comes from random.Random(SEED + trip index).
"""

import argparse
import os
import random
import subprocess
import sys
import tempfile

SEED = 20_240_401
MPH = 0.44704
HERE = os.path.dirname(os.path.abspath(__file__))

# Trip: (key, outbound label, return label, destination, its charging kind, length km,
#        road sections [(share of the length, limit mph)], why the length).
TRIPS = [
    ("work", "H2W", "W2H", "work", "work", 17.15,
     [(0.04, 25), (0.08, 35), (0.15, 45), (0.55, 65), (0.12, 45), (0.06, 35)],
     "Table 4.3: 17,150 m, about 790 s"),
    ("gym", "H2Gym", "Gym2H", "gym", "other", 6.62,
     [(0.10, 25), (0.40, 35), (0.50, 45)], "Table 4.3: 6,620 m"),
    ("lunch", "W2L", "L2W", "lunch", "other", 4.60,
     [(0.50, 35), (0.30, 25), (0.20, 35)], "Table 4.3: 4,600 m"),
    ("pt", "W2PT", "PT2W", "physical therapy", "other", 3.71,
     [(0.60, 35), (0.40, 25)], "Table 4.3: 3,710 m"),
    ("pharmacy", "H2Ph", "Ph2H", "pharmacy", "other", 4.20,
     [(0.20, 25), (0.80, 35)], "assumed: a neighbourhood pharmacy"),
    ("park", "H2Park", "Park2H", "park", "public", 9.40,
     [(0.10, 25), (0.30, 35), (0.60, 45)], "assumed: a metro park at the suburb's edge"),
    ("hardware", "H2HW", "HW2H", "hardware store", "public", 12.30,
     [(0.04, 25), (0.16, 35), (0.20, 45), (0.60, 55)], "assumed: a big-box store on a state route"),
    ("grocery", "H2Gr", "Gr2H", "grocery store", "public", 5.80,
     [(0.15, 25), (0.45, 35), (0.40, 45)], "assumed: the nearest supermarket"),
    ("event", "H2E", "E2H", "event", "public", 35.06,
     [(0.02, 25), (0.04, 35), (0.06, 45), (0.82, 65), (0.04, 45), (0.02, 35)],
     "assumed: an event across the metro area, most of it on the freeway; its length closes "
     "the week at 393 km (12,713 mi a year)"),
]

# Table 4.1, day by day: (day, weekend, [(trip key, outbound?)]).
WEEK = [
    ("Monday", False, [("work", 1), ("work", 0), ("gym", 1), ("gym", 0)]),
    ("Tuesday", False, [("work", 1), ("lunch", 1), ("lunch", 0), ("work", 0), ("gym", 1), ("gym", 0)]),
    ("Wednesday", False, [("work", 1), ("pt", 1), ("pt", 0), ("work", 0)]),
    ("Thursday", False, [("work", 1), ("lunch", 1), ("lunch", 0), ("work", 0), ("pharmacy", 1), ("pharmacy", 0)]),
    ("Friday", False, [("work", 1), ("lunch", 1), ("lunch", 0), ("work", 0), ("gym", 1), ("gym", 0)]),
    ("Saturday", True, [("park", 1), ("park", 0), ("hardware", 1), ("hardware", 0), ("gym", 1), ("gym", 0)]),
    ("Sunday", True, [("grocery", 1), ("grocery", 0), ("event", 1), ("event", 0)]),
]

# Junction spacing by limit (mph): (min m, max m), and junction types by limit.
SPACING = {25: (250, 450), 35: (400, 800), 45: (600, 1200), 55: (1000, 2000), 65: (2500, 4000)}


def junction_type(rng, mph):
    """Traffic lights and all-way stops on streets; freeways only have interchanges."""
    if mph >= 55:
        return "priority"
    u = rng.random()
    if u < 0.55:
        return "traffic_light"
    if mph <= 35 and u < 0.67:
        return "allway_stop"
    return "priority"


def corridor(rng, length_m, sections):
    """Node positions along x (m) with the limit of the road after each, and junction types."""
    xs, limits = [0.0], []
    end = 0.0
    for share, mph in sections:
        end += share * length_m
        lo, hi = SPACING[mph]
        while True:
            step = rng.uniform(lo, hi)
            if xs[-1] + step >= end - 0.5 * lo:
                xs.append(end)
                limits.append(mph)
                break
            xs.append(xs[-1] + step)
            limits.append(mph)
    xs[-1] = length_m
    kinds = ["priority"] + [junction_type(rng, min(limits[i - 1], limits[i])) for i in range(1, len(xs) - 1)] + ["priority"]
    return xs, limits, kinds


def write_network(work, key, xs, limits, kinds, rng):
    nodes = [f'<node id="n{i}" x="{x:.2f}" y="0" type="{k}"/>' for i, (x, k) in enumerate(zip(xs, kinds))]
    edges = []
    for i in range(len(xs) - 1):
        v = limits[i] * MPH
        edges.append(f'<edge id="e{i}f" from="n{i}" to="n{i + 1}" numLanes="1" speed="{v:.4f}"/>')
        edges.append(f'<edge id="e{i}b" from="n{i + 1}" to="n{i}" numLanes="1" speed="{v:.4f}"/>')
    signals = []
    for i, k in enumerate(kinds):
        if k in ("traffic_light", "allway_stop"):
            for side, y in (("s", -150.0), ("t", 150.0)):
                nodes.append(f'<node id="c{i}{side}" x="{xs[i]:.2f}" y="{y}" type="priority"/>')
                edges.append(f'<edge id="x{i}{side}i" from="c{i}{side}" to="n{i}" numLanes="1" speed="11.18"/>')
                edges.append(f'<edge id="x{i}{side}o" from="n{i}" to="c{i}{side}" numLanes="1" speed="11.18"/>')
            if k == "traffic_light":
                signals.append(f"n{i}")
    nod = os.path.join(work, f"{key}.nod.xml")
    edg = os.path.join(work, f"{key}.edg.xml")
    with open(nod, "w") as f:
        f.write("<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    with open(edg, "w") as f:
        f.write("<edges>\n" + "\n".join(edges) + "\n</edges>\n")
    half = [s for s in signals if rng.random() < 0.5]
    quarter = [s for s in signals if rng.random() < 0.5]
    net = os.path.join(work, f"{key}.net.xml")
    cmd = ["netconvert", "--node-files", nod, "--edge-files", edg, "-o", net,
           "--no-turnarounds", "true", "--tls.cycle.time", str(rng.choice([80, 90, 100, 120])),
           "--no-warnings", "true", "--no-internal-links", "false"]
    if half:
        cmd += ["--tls.half-offset", ",".join(half)]
    if quarter:
        cmd += ["--tls.quarter-offset", ",".join(quarter)]
    subprocess.run(cmd, check=True)
    return net


def drive(work, name, net, edges, depart_s):
    rou = os.path.join(work, f"{name}.rou.xml")
    with open(rou, "w") as f:
        f.write(
            '<routes>\n'
            '  <vType id="van" accel="1.5" decel="2.5" sigma="0" speedFactor="1" speedDev="0" maxSpeed="40" length="5.2"/>\n'
            f'  <vehicle id="{name}" type="van" depart="{depart_s}" departSpeed="0" departPos="0" arrivalPos="max">\n'
            f'    <route edges="{" ".join(edges)}"/>\n'
            '  </vehicle>\n</routes>\n'
        )
    fcd = os.path.join(work, f"{name}.fcd.xml")
    subprocess.run(["sumo", "-n", net, "-r", rou, "--fcd-output", fcd, "--fcd-output.distance", "true",
                    "--step-length", "1", "--no-step-log", "true", "--no-warnings", "true",
                    "--begin", str(depart_s)], check=True, env=dict(os.environ, SUMO_HOME=os.environ.get("SUMO_HOME", "/usr/share/sumo")))
    return fcd


def standstills(fcd):
    """Where (to 100 m) the vehicle came to rest after moving: its pattern of red lights."""
    import re
    out, moving, odo = [], False, 0.0
    for m in re.finditer(r'speed="([\d.]+)"', open(fcd).read()):
        v = float(m.group(1))
        odo += v
        if v < 0.1 and moving:
            out.append(round(odo, -2))
        moving = v >= 0.1
    return tuple(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--phevlab", default="target/release/phevlab")
    ap.add_argument("--keep", help="keep the SUMO files in this folder")
    args = ap.parse_args()
    work = args.keep or tempfile.mkdtemp(prefix="phevlab-week-")
    os.makedirs(work, exist_ok=True)
    routes_dir = os.path.join(HERE, "routes")
    os.makedirs(routes_dir, exist_ok=True)
    trips = {t[0]: t for t in TRIPS}
    nets = {}
    for idx, t in enumerate(TRIPS):
        key, _, _, _, _, km, sections, _ = t
        rng = random.Random(SEED + idx)
        xs, limits, kinds = corridor(rng, km * 1000.0, sections)
        nets[key] = (write_network(work, key, xs, limits, kinds, rng), len(xs) - 1, kinds)
    occurrence = {}
    seen = {}
    manifest = ["# The representative week of thesis Table 4.1, made by make_week.py with SUMO 1.15.",
                "# Assumptions: README.md beside this file.",
                "name: representative week (Table 4.1)",
                "description: >-",
                "  Nine round trips, 36 route occurrences; seeded SUMO corridors per trip, one SUMO run",
                "  per occurrence at its own departure time; every standstill a stop sign.",
                "days:"]
    n = 0
    dep_rng = random.Random(SEED + 100)
    for d, (day, weekend, legs) in enumerate(WEEK):
        manifest += [f"  - name: {day}", f"    weekend: {str(weekend).lower()}", "    trips:"]
        for key, outbound in legs:
            n += 1
            t = trips[key]
            label_base = t[1] if outbound else t[2]
            occurrence[label_base] = occurrence.get(label_base, 0) + 1
            label = f"{label_base}{occurrence[label_base]}"
            net, n_edges, kinds = nets[key]
            edges = [f"e{i}f" for i in range(n_edges)] if outbound else [f"e{i}b" for i in reversed(range(n_edges))]
            name = f"{n:02d}-{label}"
            # Each occurrence meets its own red lights (Fig. 4.3): departure times are drawn
            # until the pattern of standstills differs from the earlier occurrences' (60 tries).
            for _ in range(60):
                depart = d * 86400 + 7 * 3600 + n * 1800 + dep_rng.randrange(0, 3600)
                fcd = drive(work, name, net, edges, depart)
                pattern = standstills(fcd)
                if pattern not in seen.setdefault(label_base, set()):
                    break
            seen[label_base].add(pattern)
            if key in ("lunch", "pt"):
                origin, dest, dest_kind = ("work", t[3], t[4]) if outbound else (t[3], "work", "work")
            else:
                origin, dest, dest_kind = ("home", t[3], t[4]) if outbound else (t[3], "home", "home")
            lights = sum(k == "traffic_light" for k in kinds)
            stops = sum(k == "allway_stop" for k in kinds)
            comment = (f"{label}: {origin} to {dest}, {day} (route {n} of Table 4.1's week). Generated by\n"
                       f"campaigns/week/make_week.py with SUMO: corridor '{key}' ({t[5]} km; {t[7]}),\n"
                       f"{lights} traffic lights and {stops} all-way stops, departure {depart} s.")
            out = os.path.join(routes_dir, f"{name}.yaml")
            subprocess.run([args.phevlab, "route", "import-sumo", "--net", net, "--fcd", fcd,
                            "--name", label, "--out", out, "--comment", comment], check=True)
            manifest.append(f"      - {{label: {label}, route: routes/{name}.yaml, to: {dest}, to_kind: {dest_kind}}}")
    with open(os.path.join(HERE, "week.yaml"), "w") as f:
        f.write("\n".join(manifest) + "\n")
    # The week built into the binary (shared::campaign, `week: {routes: representative}`).
    builtin = os.path.join(HERE, "..", "..", "shared", "src", "campaign", "week_builtin.rs")
    files = ["week.yaml"] + [f"routes/{f}" for f in sorted(os.listdir(routes_dir))]
    with open(builtin, "w") as f:
        f.write("//! The representative week's files, built into the binary (`campaigns/week/`, made by\n"
                "//! `campaigns/week/make_week.py`; regenerate both together).\n\n"
                "pub(super) const FILES: &[(&str, &str)] = &[\n")
        for name in files:
            f.write(f'    (\n        "{name}",\n        include_str!("../../../campaigns/week/{name}"),\n    ),\n')
        f.write("];\n")
    print(f"wrote {n} routes and week.yaml; SUMO files in {work}", file=sys.stderr)


if __name__ == "__main__":
    main()
