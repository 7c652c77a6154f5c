#!/usr/bin/env python3
"""PySINDy side by side with `phevlab diagnose` on the same residuals (a comparison tool only).

Usage: phevlab scenarios --out DIR --seed S --score   (writes <case>.residuals.csv and
       <case>.report.json beside manifest.json), then  scripts/pysindy_compare.py DIR...

For each case, PySINDy's sparse regression (STLSQ on its PolynomialLibrary of degree 2 over the
physical features v, a, SoC, I, P_batt, temperature and the model's fuel rate) is fitted to each
channel's residual of the model without terms on the calibration recording and judged on the
held-out one. Its claim is the channel it improves most on held-out data (at least 10 %), named
by a generous fixed reading of its dominant term (fuel residual -> fuel_map_scale; voltage:
constant -> ocv_offset, with temperature -> resistance_temperature, else resistance_scale; SoC ->
capacity_fade; speed: a -> mass_error, v -> road_load_error, else road_grade; current: constant
-> hidden_aux_load, with SoC -> battery_power_limit, with I or P -> motor_loss_scale, else
regen_limit). Prints, per case, the hidden effects, PySINDy's claim and its held-out RMSE
reduction on the hidden effect's channel next to phevlab's, and the totals per logger (the
manifest's `logger`). A case whose hidden effect is outside the library (the manifest's
`expected_verdict` is `unexplained`) is right for PySINDy only if it claims nothing (it has no
notion of "a mismatch no library term explains"), for phevlab if it answers `unexplained` and
names nothing. The residuals are those phevlab starts from: the model without terms, compared
through the sensor models it fitted (a scenarios run of an older phevlab writes them raw).
"""
import csv
import json
import sys
from pathlib import Path

import numpy as np
import pysindy as ps

FEATURES = ["v", "a", "soc", "i", "p_kw", "temp", "fuel_model"]
CHANNELS = ["current", "voltage", "soc", "fuel", "speed"]
PRIMARY = {
    "fuel_map_scale": "fuel", "engine_warmup": "fuel", "capacity_fade": "soc",
    "resistance_scale": "voltage", "resistance_temperature": "voltage", "ocv_offset": "voltage",
    "road_grade": "speed", "mass_error": "speed", "road_load_error": "speed",
}


def load(path):
    rows = {"cal": [], "val": []}
    with open(path) as f:
        for r in csv.DictReader(f):
            x = [float(r["v_mps"]), float(r["a_mps2"]), float(r["soc"]), float(r["i_a"]),
                 float(r["p_batt_w"]) / 1000.0, float(r["temp_c"]), float(r["fuel_model_gps"])]
            y = [float(r["r_" + c]) for c in CHANNELS]
            rows[r["role"]].append((x, y))
    out = {}
    for k, v in rows.items():
        out[k] = (np.array([a for a, _ in v]), np.array([b for _, b in v]))
    return out


def name_of(channel, term):
    tokens = term.replace("^2", "").split(" ")
    if channel == "fuel":
        return "fuel_map_scale"
    if channel == "voltage":
        if term == "1":
            return "ocv_offset"
        return "resistance_temperature" if "temp" in tokens else "resistance_scale"
    if channel == "soc":
        return "capacity_fade"
    if channel == "speed":
        if "a" in tokens:
            return "mass_error"
        return "road_load_error" if "v" in tokens else "road_grade"
    if term == "1":
        return "hidden_aux_load"
    if "soc" in tokens:
        return "battery_power_limit"
    if "i" in tokens or "p_kw" in tokens:
        return "motor_loss_scale"
    return "regen_limit"


def sindy_case(data):
    lib = ps.PolynomialLibrary(degree=2)
    xc, yc = data["cal"]
    xv, yv = data["val"]
    lib.fit(xc)
    tc = np.asarray(lib.transform(xc))
    tv = np.asarray(lib.transform(xv))
    names = lib.get_feature_names(FEATURES)
    # Columns constant on calibration (a temperature held at 25 °C, no engine use) are dropped:
    # STLSQ's column normalisation would divide by zero.
    keep = [k for k, n in enumerate(names) if n == "1" or np.std(tc[:, k]) > 1e-9 * (1.0 + abs(np.mean(tc[:, k])))]
    tc, tv = tc[:, keep], tv[:, keep]
    names = [names[k] for k in keep]
    best = None
    gains = {}
    for j, ch in enumerate(CHANNELS):
        opt = ps.STLSQ(threshold=0.05, alpha=1e-6, normalize_columns=True)
        opt.fit(tc, yc[:, j])
        coef = np.asarray(np.ravel(opt.coef_))
        pred = tv @ coef
        before = float(np.sum(yv[:, j] ** 2))
        after = float(np.sum((yv[:, j] - pred) ** 2))
        gain = 1.0 - after / before if before > 0 else 0.0
        gains[ch] = 1.0 - np.sqrt(max(after, 0.0) / before) if before > 0 else 0.0
        scale = np.where(np.std(tc, axis=0) > 0, np.std(tc, axis=0), 1.0)
        contrib = np.abs(coef) * np.where(np.array(names) == "1", 1.0, scale)
        top = names[int(np.argmax(contrib))] if np.any(coef != 0) else None
        nterms = int(np.sum(coef != 0))
        if top is not None and gain >= 0.10 and (best is None or gain > best[1]):
            best = (ch, gain, top, nterms)
    return best, gains


def ours(report, manifest_case, channel):
    b = a = 0.0
    for s in report["signals"]:
        if s["replay"] == "component" and s["signal"] == channel and s["recording"] in manifest_case["validate"]:
            b += s["before"]["rmse"] ** 2
            a += s["after"]["rmse"] ** 2
    return 1.0 - np.sqrt(a / b) if b > 0 else float("nan")


def main(dirs):
    stats = {}
    fits_s, fits_o, terms = [], [], []
    print(f"{'case':48} {'hidden':40} {'PySINDy claims':28} {'ΔRMSE SINDy':>11} {'ΔRMSE ours':>10} {'ours named':30}")
    for d in dirs:
        d = Path(d)
        manifest = json.loads((d / "manifest.json").read_text())
        for c in manifest["cases"]:
            stem = c["case"].replace("+", "-").replace("@", "-")
            res, rep = d / f"{stem}.residuals.csv", d / f"{stem}.report.json"
            if not res.exists() or not rep.exists():
                continue
            report = json.loads(rep.read_text())
            best, gains = sindy_case(load(res))
            claim = name_of(best[0], best[2]) if best else None
            named = [e["name"] for e in report["effects"]]
            hidden = c["hidden"]
            st = stats.setdefault(c.get("logger", "-"), dict(n_eff=0, first_s=0, first_o=0, n_null=0, null_s=0, null_o=0, n_out=0, out_s=0, out_o=0))
            outside = c.get("expected_verdict") == "unexplained"
            if outside:
                st["n_out"] += 1
                st["out_s"] += int(claim is None)
                st["out_o"] += int(not named and report["verdict"] == "unexplained")
            elif hidden:
                st["n_eff"] += 1
                st["first_s"] += int(claim in hidden)
                st["first_o"] += int(bool(named) and named[0] in hidden)
                ch = PRIMARY.get(hidden[0], "current")
                fits_s.append(gains[ch])
                fits_o.append(ours(report, c, ch))
                if best:
                    terms.append(best[3])
            else:
                st["n_null"] += 1
                st["null_s"] += int(claim is None)
                st["null_o"] += int(not named and report["verdict"] == "no_mismatch")
            label = f"{claim} ({best[2]} on {best[0]}, {best[3]} terms)" if best else "-"
            effect = hidden and not outside
            print(f"{c['case']:48} {'+'.join(hidden) or '(null)':40} {label[:28]:28} "
                  f"{(fits_s[-1] if effect else float('nan')) * 100:10.0f}% {(fits_o[-1] if effect else float('nan')) * 100:9.0f}% {'+'.join(named):30}")
    print()
    print(f"{'logger':8} {'identified: PySINDy':>20} {'phevlab':>9} {'nulls clean: PySINDy':>21} {'phevlab':>9} {'out-of-lib: PySINDy':>20} {'phevlab':>9}")
    tot = {}
    for lg, st in sorted(stats.items()):
        for k, v in st.items():
            tot[k] = tot.get(k, 0) + v
    for lg, st in sorted(stats.items()) + [("all", tot)]:
        print(f"{lg:8} {st['first_s']:>12}/{st['n_eff']:<7} {st['first_o']:>3}/{st['n_eff']:<5} {st['null_s']:>13}/{st['n_null']:<7} {st['null_o']:>3}/{st['n_null']:<5} {st['out_s']:>12}/{st['n_out']:<7} {st['out_o']:>3}/{st['n_out']:<5}")
    print(f"median held-out RMSE reduction on the hidden effect's channel: PySINDy {100 * np.nanmedian(fits_s):.0f} %, phevlab {100 * np.nanmedian(fits_o):.0f} %")
    if terms:
        print(f"PySINDy terms in its claimed residual model: median {int(np.median(terms))}, max {max(terms)}")


if __name__ == "__main__":
    main(sys.argv[1:] or ["."])
