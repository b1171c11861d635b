#!/usr/bin/env python3
"""Does a door prior's peak radius follow the door? Reads `diagnose` files and compares the
dense-grid argmax of the prior with each door's true handle radius (`act --ground-truth`).

    articulate diagnose --domain door --prior P --seed-start 900000 --count 50 --json runs/p.diag
    python3 scripts/door_radius_probe.py runs/p.diag [more.diag ...] [--bin path/to/articulate]

Per file: the true radius's sd, the argmax radius's sd, the least-squares slope of argmax on
true radius, their correlation, the signed error (median, and how many too large), and how many
argmax radii lie within ±1.5 cm (the width of the success window on door 900,000, RESULTS.md).
A prior whose peak follows the door has slope ≈ 1 and correlation ≈ 1; one that puts a
population-wide radius on every door has slope ≈ 0. Files with `radius_profile` (diagnose since
session 9) add the same for the peak of the prior along the radius at the true pitch and angle
("profile"), which separates the radius decision from the choice of pitch and angle.
"""
import json, statistics, sys

from ground_truth import binary, ground_truth

args = sys.argv[1:]
exe = binary(args, default="articulate")
if not args:
    sys.exit(__doc__)


def true_radius(seed):
    return ground_truth(exe, "door", seed)["results"][0]["action"][1]


def slope_corr(x, y):
    mx, my = statistics.fmean(x), statistics.fmean(y)
    sxy = sum((a - mx) * (b - my) for a, b in zip(x, y))
    sxx = sum((a - mx) ** 2 for a in x)
    syy = sum((b - my) ** 2 for b in y)
    return sxy / sxx, sxy / (sxx * syy) ** 0.5 if syy > 0 else float("nan")


def row(path, what, rows):
    t, g = [r[0] for r in rows], [r[1] for r in rows]
    err = [b - a for a, b in rows]
    s, c = slope_corr(t, g)
    print(f"{path} | {what} | {len(rows)} | {100 * statistics.pstdev(t):.1f} | {100 * statistics.pstdev(g):.1f} | {s:.2f} | {c:.2f} | "
          f"{100 * statistics.median(err):+.1f} | {sum(e > 0 for e in err)} | {sum(abs(e) <= 0.015 for e in err)}")


print("file | peak | doors | true sd (cm) | peak sd (cm) | slope | corr. | error median (cm) | too large | within ±1.5 cm")
for path in args:
    d = json.load(open(path))
    row(path, "grid", [(true_radius(m["seed"]), m["grid"]["action"][1]) for m in d["per_mechanism"]])
    if all(m.get("radius_profile") for m in d["per_mechanism"]):
        peak = lambda prof: max(prof, key=lambda rv: rv[1])[0]
        row(path, "profile", [(true_radius(m["seed"]), peak(m["radius_profile"])) for m in d["per_mechanism"]])
