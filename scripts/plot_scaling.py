#!/usr/bin/env python3
"""#12's scaling figure for one domain: CPP interactions-to-success (median, q25–q75 band) and
zero-shot NN-only / CPP-T (T = 10) success against L, faithful and paper-plus recipes, from two
experiment folders (their pooled.csv), with GP-UCB's median as the no-prior line.

    .venv/bin/python scripts/plot_scaling.py door docs/figures \\
        runs/experiments/door-scaling-faithful runs/experiments/door-scaling-paper-plus

Writes OUT/scaling-DOMAIN.{png,svg} and prints the table docs/RESULTS.md shows.
"""
import csv
import json
import math
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Okabe-Ito: one distinct, colour-blind-safe colour per recipe.
RECIPES = [("faithful", "#E69F00", "o"), ("paper-plus", "#0072B2", "s")]  # paper-plus: the warm-start chain
NOUN = {"door": "doors", "slider": "sliders"}


def rows(folder):
    """pooled.csv of an experiment: {(agent, L): row} and the GP-UCB baseline row."""
    table = list(csv.DictReader((pathlib.Path(folder) / "pooled.csv").open()))
    per_l = {(r["agent"], int(r["L"])): r for r in table if r["L"] != "-"}
    gp = next((r for r in table if r["agent"] == "gp-ucb" and r["L"] == "-"), None)
    return per_l, gp


def rate(row):
    return 100 * int(row["successes"]) / int(row["count"])


def main(domain, out, faithful, paper_plus):
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    print("| recipe | L | CPP median (q25–q75) | CPP successes | NN-only | CPP-T (T = 10) |")
    print("|---|---|---|---|---|---|")
    top, ticks, gp_median, evaluated = 0.0, set(), None, None
    for (name, colour, marker), folder in zip(RECIPES, (faithful, paper_plus)):
        if not (pathlib.Path(folder) / "pooled.csv").exists():
            print(f"({name}: no pooled.csv in {folder}; left out)", file=sys.stderr)
            continue
        per_l, gp = rows(folder)
        exp = json.loads((pathlib.Path(folder) / "results.json").read_text())["experiment"]
        evaluated = (exp["n"], exp["eval_seed_start"])
        gp_median = gp_median if gp is None else float(gp["median"])
        ls = sorted(l for agent, l in per_l if agent == "cpp")
        ticks.update(ls)
        cpp = [per_l[("cpp", l)] for l in ls]
        med, q25, q75 = ([float(r[k]) for r in cpp] for k in ("median", "q25", "q75"))
        nn = [rate(per_l[("nn-only", l)]) for l in ls]
        cppt = [rate(per_l[("cpp-t", l)]) for l in ls]
        for l, r, n, t in zip(ls, cpp, nn, cppt):
            print(f"| {name} | {l:,} | {float(r['median']):g} ({float(r['q25']):g}–{float(r['q75']):g}) "
                  f"| {r['successes']}/{r['count']} | {n:.0f} % | {t:.0f} % |")
        top = max(top, *q75)
        a.fill_between(ls, q25, q75, color=colour, alpha=0.18, lw=0)
        a.plot(ls, q25, color=colour, lw=0.6, alpha=0.6)
        a.plot(ls, q75, color=colour, lw=0.6, alpha=0.6)
        a.plot(ls, med, marker=marker, ms=4, color=colour, label=f"{name}: CPP median")
        b.plot(ls, nn, marker=marker, ms=4, color=colour, label=f"{name}: NN-only (zero-shot)")
        b.plot(ls, cppt, marker=marker, ms=4, mfc="white", ls="--", color=colour, label=f"{name}: CPP-T (T = 10)")
    if gp_median is not None:
        a.axhline(gp_median, color="#555555", ls=":", lw=1.2, label=f"GP-UCB, no prior ({gp_median:g})")
        top = max(top, gp_median)
    top = min(100, int(math.ceil(top / 5.0) * 5) + 2)
    xt = [t for t in sorted(ticks) if t in (10, 30, 100, 300, 1000, 2000)] or sorted(ticks)
    step = 2 if top <= 20 else 5 if top <= 50 else 10
    a.set(xscale="log", ylim=(-0.5, top), xlabel=f"training {NOUN[domain]} L", ylabel="interactions to success")
    a.set_yticks(range(0, top + 1, step))
    a.text(0.99, 0.98, "median; band q25–q75", transform=a.transAxes, ha="right", va="top", fontsize=7, color="#555555")
    b.set(xscale="log", ylim=(0, 102), xlabel=f"training {NOUN[domain]} L", ylabel="success within the budget (%)")
    for ax in (a, b):
        ax.set_xticks(xt)
        ax.set_xticklabels([f"{t:,}" for t in xt])
        ax.minorticks_off()
        ax.grid(alpha=0.25, lw=0.5)
    a.legend(fontsize=7, frameon=False, loc="upper center")
    b.legend(fontsize=7, frameon=False, loc="center left", bbox_to_anchor=(0.0, 0.45))
    n, seeds = evaluated or (0, 0)
    fig.suptitle(f"{NOUN[domain].capitalize()} against L: one model per recipe and L, {n} novel {NOUN[domain]} "
                 f"(seeds {seeds:,}+)", fontsize=10)
    fig.tight_layout()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for ext in ("png", "svg"):
        fig.savefig(out / f"scaling-{domain}.{ext}", dpi=150)


if __name__ == "__main__":
    if len(sys.argv) != 5 or sys.argv[1] not in NOUN:
        sys.exit(__doc__)
    main(*sys.argv[1:])
