#!/usr/bin/env python3
"""Prints a campaign's findings beside the thesis's (ch. 4-5), number by number where the thesis
gives one. Usage: scripts/compare-ch5.py <out dir of `phevlab run`> (needs only python3)."""

import csv
import json
import statistics
import sys
from collections import defaultdict

out = sys.argv[1] if len(sys.argv) > 1 else "out/thesis"
summary = json.load(open(f"{out}/summary.json"))
var = list(csv.DictReader(open(f"{out}/variations.csv")))
reg = list(csv.DictReader(open(f"{out}/regions.csv")))
sample = list(csv.DictReader(open(f"{out}/sample.csv")))
cells = {(c["frequency"], c["mode"]): c for c in summary["cells"]}
freqs = sorted({c["frequency"] for c in summary["cells"]})
real = [f for f in freqs if f <= 11]
R, G = "route_by_route", "grouped"


def med(f, mode, key):
    return cells[(f, mode)][key]["median"]


w = summary["work"]
print(f"campaign {summary['campaign']}: {summary['variations']} variations, {summary['routes']} routes, "
      f"{summary['week_distance_km']:.1f} km")
print(f"stages solved: backward {w['backward_stages_solved']:,} (plain {w['backward_stages_plain']:,}, "
      f"{w['backward_stages_plain'] / w['backward_stages_solved']:.0f}x fewer), forward "
      f"{w['forward_stages_solved']:,} (plain {w['forward_stages_plain']:,})")
print("\n1. weekly energy [MJ], median route by route / grouped (thesis: falls with frequency, converges near 300 MJ)")
print("   " + "  ".join(f"{f}:{med(f, R, 'energy_mj'):.0f}/{med(f, G, 'energy_mj'):.0f}" for f in freqs))
spread11 = cells[(11, R)]["energy_mj"] if (11, R) in cells else None
if spread11:
    print(f"   11 charges, route by route: min {spread11['min']:.0f}, max {spread11['max']:.0f} MJ "
          f"(spread {spread11['max'] - spread11['min']:.0f} MJ; thesis: about 100 MJ)")
print(f"   converged (most charges): {med(freqs[-1], R, 'energy_mj'):.1f} MJ (thesis: about 300 MJ)")
print("\n2. energy savings, route by route less grouped [MJ], median (thesis: peak near 5 charges, medians within 4 MJ)")
sav = {f: med(f, R, "energy_savings_mj") for f in real}
print("   " + "  ".join(f"{f}:{v:.1f}" for f, v in sav.items()))
if sav:
    print(f"   peak at {max(sav, key=sav.get)} charges; medians span {max(sav.values()) - min(sav.values()):.1f} MJ")
print("\n3. MPG and MPGe, median route by route (thesis: MPG rises faster than linearly, MPGe about linearly)")
mpg = [med(f, R, "mpg") for f in real]
mpge = [med(f, R, "mpge") for f in real]
print("   MPG  " + " ".join(f"{x:.1f}" for x in mpg))
print("   MPGe " + " ".join(f"{x:.1f}" for x in mpge))
d_mpg = [b - a for a, b in zip(mpg, mpg[1:])]
d_mpge = [b - a for a, b in zip(mpge, mpge[1:])]
if d_mpg:
    print(f"   MPG step per charge: first {d_mpg[0]:.1f}, last {d_mpg[-1]:.1f}; MPGe step: first {d_mpge[0]:.1f}, "
          f"last {d_mpge[-1]:.1f} (mean {statistics.mean(d_mpge):.2f}, sd {statistics.pstdev(d_mpge):.2f})")
print("\n4. utility factor, median route by route (thesis: about +5 % per extra charge)")
uf = [med(f, R, "utility_factor") for f in real]
print("   " + " ".join(f"{x:.3f}" for x in uf))
if len(uf) > 1:
    print(f"   mean step {100 * (uf[-1] - uf[0]) / (len(uf) - 1):.1f} percentage points per charge")
rr = [r for r in reg if r["mode"] == R]
over = [float(r["utility_factor"]) for r in rr if float(r["distance_km"]) > 100]
if over:
    print(f"   regions over 100 km between charges: {len(over)}, utility factor max {max(over):.3f} "
          f"(thesis: below 0.40)")
print("\n5. look-ahead by distance between charges: per-region MPGe gain, grouped over route by route, %")
pair = defaultdict(dict)
for r in reg:
    pair[(r["frequency"], r["variation"], r["region"])][r["mode"]] = r
bins = [(0, 20), (20, 34.3), (34.3, 60), (60, 100), (100, 130), (130, 200), (200, 400)]
for lo, hi in bins:
    gains = []
    for p in pair.values():
        if R in p and G in p and lo <= float(p[R]["distance_km"]) < hi:
            a, b = float(p[R]["mpge"]), float(p[G]["mpge"])
            if a == a and b == b and b > 0:
                gains.append((b - a) / b * 100)
    if gains:
        print(f"   {lo:5.1f}-{hi:5.1f} km: n {len(gains):5d}, median {statistics.median(gains):5.2f} %, "
              f"max {max(gains):5.2f} %")
print("   (thesis: similar below 34.3 km; 34.3-130 km gains the most)")
print("\n6. MPGe gain, Eq. 5.3 (thesis: mean and max peak at 12 charges, min at 6)")
gain = {f: cells[(f, G)]["mpge_gain_percent"] for f in freqs}
print("   mean " + " ".join(f"{f}:{g['mean']:.2f}" for f, g in gain.items()))
print(f"   mean peaks at {max(gain, key=lambda f: gain[f]['mean'])}, max at "
      f"{max(gain, key=lambda f: gain[f]['max'])}, min at {max(gain, key=lambda f: gain[f]['min'])} charges")
best = {f: cells[(f, R)]["mpge"]["max"] for f in freqs}
top = max(best.values())
print(f"   highest MPGe {top:.1f}, first reached within 0.5 % at {min(f for f in freqs if best[f] >= 0.995 * top)} "
      f"charges (thesis: 22)")
print("\n7. Table 4.3 sample (thesis totals: 146 km, fuel 3,142 g route by route vs 2,927 g grouped, "
      "battery 16.5 vs 16.8 kWh, 7,316 vs 7,302 s)")
for r in sample:
    print(f"   {r['route']:12s} {float(r['distance_m']):8.0f} m  fuel {float(r['fuel_g_route_by_route']):7.1f} / "
          f"{float(r['fuel_g_grouped']):7.1f} g  battery {float(r['battery_kwh_route_by_route']):6.2f} / "
          f"{float(r['battery_kwh_grouped']):6.2f} kWh  time {float(r['travel_time_s_route_by_route']):7.1f} / "
          f"{float(r['travel_time_s_grouped']):7.1f} s")
