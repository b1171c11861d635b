#!/usr/bin/env python3
"""Slider data scaling (docs/RESULTS.md, "Sliders beyond the paper's L"): CPP interactions
(median and quartiles) and NN-only zero-shot success against L, faithful and paper-plus recipes.

    .venv/bin/python scripts/plot_slider_scaling.py runs/scaling/eval-1000000 docs/zero-shot [GP_UCB_MEDIAN]

Reads scripts/slider_scaling.sh's files RECIPE-LL-{cpp,nn-only}.json (and the training logs
RECIPE-LL.csv one folder up, for the epochs and best validation MSE); prints the table too.
"""
import csv
import json
import pathlib
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

RECIPES = {"faithful": ("#E69F00", "o", "faithful (10 epochs)"),
           "paper-plus": ("#0072B2", "s", "paper-plus (symmetry; ≤ 10,000 mechanism passes)")}


def outcomes(path):
    return json.loads(path.read_text())["per_mechanism"]


def training(path):
    """(epochs, best validation MSE) of a training log, or ("?", nan) when it is missing."""
    if not path.exists():
        return "?", float("nan")
    rows = list(csv.DictReader(path.open()))
    vals = [float(r["validation_loss"]) for r in rows if r["validation_loss"] != "NaN"]
    return len(rows), min(vals, default=float("nan"))


def main(folder, out, gp_ucb=None):
    folder, out = pathlib.Path(folder), pathlib.Path(out)
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    all_ls = set()
    print("| recipe | L | epochs | best val. MSE | CPP median (q25–q75) | NN-only |")
    print("|---|---|---|---|---|---|")
    for recipe, (colour, marker, label) in RECIPES.items():
        ls = sorted(int(m.group(1)) for f in folder.glob(f"{recipe}-L*-cpp.json")
                    if (m := re.fullmatch(rf"{recipe}-L(\d+)-cpp\.json", f.name)))
        if not ls:
            continue
        all_ls.update(ls)
        cpp = [[o["interactions"] for o in outcomes(folder / f"{recipe}-L{l}-cpp.json")] for l in ls]
        nn = [100 * np.mean([o["success"] for o in outcomes(folder / f"{recipe}-L{l}-nn-only.json")]) for l in ls]
        q = np.array([np.percentile(v, [25, 50, 75]) for v in cpp])
        for l, row, r in zip(ls, q, nn):
            epochs, mse = training(folder.parent / f"{recipe}-L{l}.csv")
            print(f"| {recipe} | {l:,} | {epochs} | {mse:.1e} | {row[1]:g} ({row[0]:g}–{row[2]:g}) | {r:.0f} % |")
        a.fill_between(ls, q[:, 0], q[:, 2], color=colour, alpha=0.2, lw=0)
        a.plot(ls, q[:, 1], marker=marker, ls="-", color=colour, label=label)
        b.plot(ls, nn, marker=marker, ls="-", color=colour, label=label)
    ticks = sorted(all_ls)
    if gp_ucb is not None:
        a.axhline(float(gp_ucb), color="#555555", ls="--", lw=1, label=f"GP-UCB, no prior ({float(gp_ucb):g})")
    top = 20
    a.set(xscale="log", xlabel="training sliders L", ylabel="interactions to success",
          ylim=(-0.5, top), xticks=ticks)
    a.set_yticks(range(0, top + 1, 2))
    a.text(0.99, 0.98, f"median, q25–q75 band (clipped at {top})", transform=a.transAxes, ha="right", va="top", fontsize=7, color="#555555")
    b.set(xscale="log", xlabel="training sliders L", ylabel="NN-only zero-shot success (%)", ylim=(0, 100), xticks=ticks)
    for ax in (a, b):
        ax.set_xticklabels([f"{t:,}" for t in ticks])
        ax.minorticks_off()
    handles, labels = a.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, frameon=False, fontsize=8)
    fig.suptitle("Sliders against L: one model per recipe and L, 50 novel sliders", fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    out.mkdir(parents=True, exist_ok=True)
    for ext in ("png", "svg"):
        fig.savefig(out / f"slider-scaling.{ext}", dpi=150)


if __name__ == "__main__":
    main(*sys.argv[1:4])
