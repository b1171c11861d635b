#!/usr/bin/env python3
"""The paper's figures for both recipes, as PNG and SVG (docs/RESULTS.md, "Paper figures").

    python3 scripts/paper_figures.py --out docs/figures \
        --faithful docs/paper/pooled.csv --plus docs/paper-plus/pooled.csv \
        --door-data runs/augment/data-door-100 runs/paper-figures/data-door-random-100 \
        --maps runs/paper-figures/maps

Inputs are what the Rust side writes: `pooled.csv` of `articulate experiment` (pooled over
models and novel mechanisms per L), `collect-log.jsonl` of `articulate collect`, and the JSON of
`articulate prior-map`. Colours are the Okabe-Ito palette (colour-blind safe), one per method;
medians with 25-75 % whiskers, dodged so that no interval hides another.
"""
import argparse
import csv
import glob
import json
import os
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

OKABE = {
    "black": "#000000", "orange": "#E69F00", "sky": "#56B4E9", "green": "#009E73",
    "yellow": "#F0E442", "blue": "#0072B2", "vermillion": "#D55E00", "purple": "#CC79A7",
}
plt.rcParams.update({"font.size": 9, "axes.spines.top": False, "axes.spines.right": False,
                     "savefig.dpi": 150, "figure.dpi": 100, "legend.frameon": False})


def read_pooled(path):
    rows = defaultdict(dict)
    with open(path) as f:
        for r in csv.DictReader(f):
            key = (r["domain"], r["agent"], r["strategy"])
            rows[key][r["L"]] = {k: float(r[k]) for k in
                                 ["count", "successes", "median", "q25", "q75", "regret_median", "regret_q25", "regret_q75"]}
    return rows


def save(fig, out, name, dpi=150):
    os.makedirs(out, exist_ok=True)
    for ext in ("png", "svg"):
        fig.savefig(os.path.join(out, f"{name}.{ext}"), bbox_inches="tight", dpi=dpi)
    plt.close(fig)
    print(f"wrote {out}/{name}.png/.svg")


def series(rows, key, field):
    pts = sorted((int(l), v) for l, v in rows.get(key, {}).items() if l != "-")
    ls = np.array([p[0] for p in pts], dtype=float)
    if field == "interactions":
        m, lo, hi = ([p[1][k] for p in pts] for k in ("median", "q25", "q75"))
    else:
        m, lo, hi = ([p[1][k] for p in pts] for k in ("regret_median", "regret_q25", "regret_q75"))
    return ls, np.array(m), np.array(lo), np.array(hi)


def dodged(ax, ls, m, lo, hi, offset, **kw):
    """Median markers with 25-75 % whiskers, shifted by `offset`; joined only where L is dense."""
    x = ls + offset
    fmt = "-o" if len(ls) > 2 else "o"
    ax.errorbar(x, m, yerr=[m - lo, hi - m], fmt=fmt, ms=4, lw=1.4, capsize=2.5, elinewidth=1.0, **kw)


def baseline(ax, rows, domain, agent, colour, label):
    """A baseline's interactions to success: median dashed, quartiles dotted, across the axes."""
    r = rows.get((domain, agent, "-"), {}).get("-")
    if r is None:
        return
    m, lo, hi = r["median"], r["q25"], r["q75"]
    ax.axhline(m, color=colour, lw=1.3, ls="--", label=f"{label} (median {m:g}, 25-75 % dotted)")
    for v in (lo, hi):
        ax.axhline(v, color=colour, lw=0.8, ls=":")


STRATEGY_LABEL = {"gp-ucb": "GP-UCB data", "random": "random data", "gp-ucb-random": "GP-UCB + random data"}


def plus_strategy(plus, domain):
    """The data strategy of the paper-plus run in `domain` (its doors may learn from both passes)."""
    found = sorted(s for (d, a, s) in plus if d == domain and a == "cpp")
    return found[0] if found else "gp-ucb"


def models_of(rows, domain, strategy, n=50):
    """How many models a pooled row holds (its count over the N novel mechanisms)."""
    counts = [v["count"] for k, by_l in rows.items() if k[0] == domain and k[1] == "cpp" and k[2] == strategy
              for l, v in by_l.items() if l != "-"]
    return int(round(max(counts) / n)) if counts else 0


def regret_vs_l(faithful, plus, out):
    """Interactions to success against L, per domain: the paper's main figure."""
    for domain, ymax in (("slider", 35), ("door", 105)):
        fig, ax = plt.subplots(figsize=(5.2, 3.2))
        ps = plus_strategy(plus, domain)
        methods = [
            (faithful, ("cpp", "gp-ucb"), OKABE["blue"], "CPP, faithful recipe, GP-UCB data", -1.6),
            (faithful, ("cpp", "random"), OKABE["sky"], "CPP, faithful recipe, random data", 0.0),
            (plus, ("cpp", ps), OKABE["vermillion"], f"CPP, paper-plus recipe, {STRATEGY_LABEL[ps]}", 1.6),
        ]
        for rows, (agent, strat), colour, label, off in methods:
            ls, m, lo, hi = series(rows, (domain, agent, strat), "interactions")
            if len(ls):
                dodged(ax, ls, m, lo, hi, off, color=colour, label=label)
        baseline(ax, faithful, domain, "gp-ucb", OKABE["green"], "GP-UCB")
        if domain == "slider":
            baseline(ax, faithful, domain, "random", OKABE["black"], "Random")
        else:
            ax.axhline(100, color=OKABE["black"], lw=0.8, ls="-", alpha=0.4)
            ax.text(104, 101, "cap = Random's median", va="bottom", ha="right", fontsize=7, color="0.3")
        ax.set_xlabel("L, training mechanisms (M = 100 interactions each)")
        ax.set_ylabel("interactions to success")
        k_f, k_p = models_of(faithful, domain, "gp-ucb"), models_of(plus, domain, ps)
        pooled = f"{k_f} models × 50 novel mechanisms" + ("" if k_p == k_f else f" (paper-plus: {k_p} × 50)")
        ax.set_title(f"{domain}s: {pooled}", fontsize=9)
        ax.set_ylim(0, ymax)
        ax.set_xlim(5, 105)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
        save(fig, out, f"regret-vs-L-{domain}")


def nn_vs_cpp_t(faithful, plus, out):
    """Zero-shot (NN only) and CPP-T (T = 10) success rates and regret against L."""
    for domain in ("slider", "door"):
        fig, (a, b) = plt.subplots(1, 2, figsize=(7.4, 3.0))
        ps = plus_strategy(plus, domain)
        methods = [
            (faithful, "nn-only", "gp-ucb", OKABE["blue"], "NN only, faithful", "o", -1.8),
            (faithful, "cpp-t", "gp-ucb", OKABE["sky"], "CPP-T (T = 10), faithful", "s", -0.6),
            (plus, "nn-only", ps, OKABE["vermillion"], "NN only, paper-plus", "o", 0.6),
            (plus, "cpp-t", ps, OKABE["orange"], "CPP-T (T = 10), paper-plus", "s", 1.8),
        ]
        for rows, agent, strat, colour, label, marker, off in methods:
            pts = sorted((int(l), v) for l, v in rows.get((domain, agent, strat), {}).items() if l != "-")
            if not pts:
                continue
            ls = np.array([p[0] for p in pts], dtype=float)
            rate = np.array([100 * p[1]["successes"] / p[1]["count"] for p in pts])
            joined = "-" if len(ls) > 2 else "none"
            a.plot(ls + off, rate, marker=marker, ms=4, lw=1.4, ls=joined, color=colour, label=label)
            _, m, lo, hi = series(rows, (domain, agent, strat), "regret")
            b.errorbar(ls + off, m, yerr=[m - lo, hi - m], fmt=marker, ls=joined, ms=4, lw=1.4, capsize=2.5, color=colour, label=label)
        a.set_ylabel("success on the novel mechanism (%)")
        a.set_ylim(0, 100)
        b.set_ylabel("regret of the final best estimate")
        b.set_ylim(0, 1.05)
        for ax in (a, b):
            ax.set_xlabel("L, training mechanisms")
            ax.set_xlim(5, 105)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        a.yaxis.set_major_locator(MaxNLocator(integer=True))
        fig.legend(*a.get_legend_handles_labels(), fontsize=7, loc="upper center", bbox_to_anchor=(0.5, 0.02), ncol=4)
        data = "GP-UCB data" if ps == "gp-ucb" else f"faithful: GP-UCB data; paper-plus: {STRATEGY_LABEL[ps]}"
        fig.suptitle(f"{domain}s: the network alone against CPP with T = 10 GP-UCB steps ({data})", fontsize=9)
        fig.tight_layout()
        save(fig, out, f"nn-vs-cpp-t-{domain}")


def door_histograms(dirs, out):
    """Net motion / best possible of the door training interactions, per collection strategy."""
    fig, axes = plt.subplots(1, len(dirs), figsize=(3.3 * len(dirs), 2.6), sharey=True, squeeze=False)
    colours = [OKABE["blue"], OKABE["orange"]]
    for ax, d, colour in zip(axes[0], dirs, colours):
        v, strategy = [], os.path.basename(d.rstrip("/"))
        with open(os.path.join(d, "collect-log.jsonl")) as f:
            for line in f:
                rec = json.loads(line)
                v.extend(1.0 - r["regret"] for r in rec["results"])
        v = np.clip(np.array(v), 0, 1)
        label = "random" if "random" in strategy else "GP-UCB"
        ax.hist(v, bins=np.linspace(0, 1, 21), color=colour, edgecolor="white", linewidth=0.5)
        ax.set_title(f"{label} data: {len(v):,} interactions, {np.mean(v > 0.95):.0%} open it", fontsize=8)
        ax.set_xlabel("net motion / best possible")
    axes[0][0].set_ylabel("interactions")
    fig.suptitle("doors: what the training data shows the network (L = 100, M = 100)", fontsize=9)
    fig.tight_layout()
    save(fig, out, "door-training-data")


def prior_maps(maps_dir, out):
    """The prior's polar map on novel sliders as L grows, for each recipe (rows: recipe × slider)."""
    files = sorted(glob.glob(os.path.join(maps_dir, "*.json")))
    if not files:
        return
    maps = [json.load(open(f)) | {"file": os.path.basename(f)} for f in files]
    # file names: RECIPE-L-SEED.json
    keys = sorted({(m["file"].split("-")[0], int(m["file"].split("-")[2].split(".")[0])) for m in maps})
    ls = sorted({int(m["file"].split("-")[1]) for m in maps})
    fig, axes = plt.subplots(len(keys), len(ls), figsize=(1.7 * len(ls) + 0.8, 1.75 * len(keys)), squeeze=False)
    for r, (recipe, seed) in enumerate(keys):
        for c, l in enumerate(ls):
            ax = axes[r][c]
            ax.set_xticks([])
            ax.set_yticks([])
            for s in ax.spines.values():
                s.set_visible(False)
            m = next((m for m in maps if m["file"] == f"{recipe}-{l}-{seed}.json"), None)
            if m is None:
                continue
            n = m["size"]
            img = np.array([np.nan if v is None else v for v in m["values"]]).reshape(n, n)
            im = ax.imshow(img / m["r_star"], cmap="viridis", vmin=0, vmax=1, extent=(0, 1, 1, 0), interpolation="bilinear")
            t = m.get("ground_truth_uv")
            if t:
                ax.plot(t[0], t[1], marker="o", ms=7, mfc="none", mec="white", mew=1.5)
            ax.plot([0, 1], [0.5, 0.5], color="white", lw=0.5, alpha=0.6)
            if r == 0:
                ax.set_title(f"L = {l}", fontsize=9)
            if c == 0:
                name = {"faithful": "faithful recipe", "plus": "paper-plus recipe"}.get(recipe, recipe)
                ax.set_ylabel(f"{name}\nslider {seed:,}", fontsize=8)
    cb = fig.colorbar(im, ax=axes, shrink=0.7, pad=0.02)
    cb.set_label("prior / r* (clipped at 1)")
    fig.suptitle("The prior on novel sliders: angle = motion direction seen in the view, radius = |q|; "
                 "ring: the ground-truth action; line: the pitch seam", fontsize=8)
    save(fig, out, "prior-maps-slider", dpi=110)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--out", default="docs/figures")
    p.add_argument("--faithful", default="docs/paper/pooled.csv")
    p.add_argument("--plus", default="docs/paper-plus-lite/pooled.csv")
    p.add_argument("--door-data", nargs="*", default=[])
    p.add_argument("--maps", default=None)
    a = p.parse_args()
    faithful, plus = read_pooled(a.faithful), read_pooled(a.plus)
    regret_vs_l(faithful, plus, a.out)
    nn_vs_cpp_t(faithful, plus, a.out)
    if a.door_data:
        door_histograms(a.door_data, a.out)
    if a.maps:
        prior_maps(a.maps, a.out)


if __name__ == "__main__":
    main()
