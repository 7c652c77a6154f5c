#!/usr/bin/env bash
# Chapter-2 validation of phevlab's simulator and CD-CS baseline (numbers for the report, not a
# test). Run from the repository root with ../shared/data present:
#   cargo build --release -p phevlab && scripts/validate-ch2.sh
# 1. Table 2.2 (thesis): FTP-75 and modified MCT at the thesis's SoC0, 5,730 lb, P_AUX = 35 W.
# 2. EPA unadjusted charge-sustaining fuel economy at 5,250 lb (2,381.4 kg), P_AUX = 35 W
#    (accessories off, as instrumented), fuel at zero net battery energy by the SAE J1711-style
#    linear regression of fuel on net battery energy over two runs starting at 26 % and 27 % SoC.
# 3. Charge-depleting consumption on UDDS, FTP-75 and HWFET, and the implied range.
# 4. bench sim.
set -euo pipefail
BIN=${BIN:-./target/release/phevlab}
CYCLES=${CYCLES:-../shared/data/cycles}
export BIN CYCLES
python3 - <<'PY'
import json, os, subprocess
BIN, CYCLES = os.environ["BIN"], os.environ["CYCLES"]
def sim(cycle, soc0, *extra):
    out = subprocess.run([BIN, "simulate", "--cycle", cycle, "--cycles-dir", CYCLES, "--soc0", str(soc0), "--json", *extra],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)

print("1. Table 2.2 layout (model | thesis), 2,599 kg, aux 35 W")
thesis = [("ftp75", "CD", 85.79, 67.67, 0, 2.90, 1760), ("ftp75", "CD", 61.68, 41.68, 0, 3.20, 1757),
          ("ftp75", "CD-CS", 34.46, 25.66, 508.05, 1.41, 1756), ("mct", "CS", 26.43, 27.03, 3032.1, -0.10, 2149),
          ("mct", "CD-CS", 50.30, 27.01, 2053.4, 3.73, 2162), ("mct", "CD-CS", 86.35, 26.98, 513.78, 9.50, 2149)]
print(f"{'cycle':6} {'EMS':6} {'SoC0 %':>7} {'SoC_N %':>15} {'fuel g':>17} {'battery kWh':>15} {'time s':>11} {'dist km':>7}")
for cyc, ems, s0, sn, fuel, kwh, t in thesis:
    d = sim(cyc, s0 / 100, "--aux-w", "35")
    print(f"{cyc:6} {ems:6} {s0:7.2f} {100*d['soc_final']:7.2f}|{sn:6.2f} {d['fuel_g']:8.1f}|{fuel:7.1f} "
          f"{d['battery_kwh']:7.2f}|{kwh:6.2f} {d['travel_time_s']:5.0f}|{t:4d} {d['distance_m']/1000:7.2f}")

print("\n2. EPA unadjusted CS fuel economy, 2,381.4 kg (5,250 lb), aux 35 W")
for cyc, epa in [("ftp75", 43.3), ("hwfet", 42.9), ("us06", 30.7)]:
    runs = [sim(cyc, s, "--mass-kg", "2381.4", "--aux-w", "35") for s in (0.26, 0.27)]
    (a, b) = runs
    slope = (b["fuel_g"] - a["fuel_g"]) / (b["battery_kwh"] - a["battery_kwh"])
    fuel0 = a["fuel_g"] - slope * a["battery_kwh"]
    mpg0 = a["distance_m"] / 1609.344 / (fuel0 / 2820.1)
    for r in runs:
        print(f"   {cyc:6} SoC0 {100*r['soc_initial']:5.2f} % -> {100*r['soc_final']:5.2f} % (ΔSoC {100*(r['soc_final']-r['soc_initial']):+5.2f}), "
              f"fuel {r['fuel_g']:6.1f} g, net battery {r['battery_kwh']:+6.3f} kWh, raw {r['mpg']:5.2f} mpg")
    print(f"   {cyc:6} at zero net battery energy: {fuel0:6.1f} g = {mpg0:5.2f} mpg vs EPA {epa} ({100*(mpg0/epa-1):+5.1f} %), "
          f"slope {-slope:5.0f} g/kWh")

print("\n3. Charge-depleting consumption from 90 % SoC, aux 35 W")
for mass in ("2599", "2381.4"):
    res = {}
    for cyc in ("udds", "ftp75", "hwfet"):
        d = sim(cyc, 0.90, "--aux-w", "35", "--mass-kg", mass)
        per_km = d["battery_kwh"] / (d["distance_m"] / 1000)
        kwh_per_soc = d["battery_kwh"] / (d["soc_initial"] - d["soc_final"])
        res[cyc] = (per_km, kwh_per_soc)
        print(f"   {mass:>6} kg {cyc:6}: {d['battery_kwh']:5.3f} kWh for {100*(d['soc_initial']-d['soc_final']):5.2f} % SoC over "
              f"{d['distance_m']/1000:5.2f} km = {1000*per_km:5.1f} Wh/km ({1609.344*per_km:5.1f} Wh/mi), fuel {d['fuel_g']:.0f} g")
    usable = res["udds"][1] * (0.90 - 0.26)
    r_city = usable / res["udds"][0] / 1.609344
    r_hwy = usable / res["hwfet"][0] / 1.609344
    label = 0.7 * (0.55 * r_city + 0.45 * r_hwy)
    print(f"   {mass:>6} kg usable 90 % -> 26 %: {usable:5.2f} kWh; unadjusted range UDDS {r_city:5.1f} mi, HWFET {r_hwy:5.1f} mi; "
          f"label-style 0.7 x (55/45) = {label:5.1f} mi (label: 33 mi)")
PY
echo
echo "4. bench sim"
"$BIN" bench sim --cycles-dir "$CYCLES" --runs 2000
