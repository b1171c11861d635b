#!/usr/bin/env python3
"""Every figure and table of docs/results/ from what the Rust side writes (`make figures` runs
the ones whose inputs are committed). One script, one subcommand per figure kind:

    scripts/figures.py paper --faithful docs/results/runs/paper/pooled.csv \
        --plus docs/results/runs/paper-plus/pooled.csv --out docs/results/figures \
        [--door-data DIR ...] [--maps DIR]          # the paper's figures, both recipes
    scripts/figures.py scaling door docs/results/runs/door-scaling-faithful \
        docs/results/runs/door-scaling-paper-plus --out docs/results/figures   # against L
    scripts/figures.py table runs/experiments/paper-plus   # pooled + per-model markdown table
    scripts/figures.py images runs/images/reference runs/images/randomised   # #28's image pairs
    scripts/figures.py coverage slider runs/continual/continual/stream/slider.jsonl \
        runs/open-slider/collect-log.jsonl          # what a closed loop's data hold
    scripts/figures.py continual docs/results/runs/continual \
        --open docs/results/runs/paper-plus/pooled.csv --out docs/results/figures   # closed vs open loop
    scripts/figures.py paired A.json B.json   # median difference of two evaluate runs, paired bootstrap CI
    scripts/figures.py protocol-paired docs/results/runs/paper-plus-fitted   # every agent and L against gp-ucb-fitted
    scripts/figures.py protocol-compare runs/A runs/B   # two recipes on the same seeds, A − B per agent and L
    scripts/figures.py continual-compare runs/A runs/B --eval-seed 900000   # two closed loops, A − B per retrain
    scripts/figures.py continual-mcnemar runs/A runs/B --eval-seeds 900000 1000000   # zero-shot after 100, paired (McNemar)

Inputs: `pooled.csv` and `results.json` of `articulate experiment`, its `units/*.json`,
`collect-log.jsonl` of `articulate collect`, the JSON of `articulate prior-map`. Colours are the
Okabe-Ito palette (colour-blind safe); medians with 25-75 % whiskers or bands.
"""
import argparse
import csv
import glob
import json
import math
import os
import pathlib
import statistics
import sys
from collections import defaultdict

# matplotlib and numpy only for the figures (`table` needs the standard library alone).
plt = np = MaxNLocator = None


def _plotting():
    global plt, np, MaxNLocator
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    plt.rcParams.update({"font.size": 9, "axes.spines.top": False, "axes.spines.right": False,
                         "savefig.dpi": 150, "figure.dpi": 100, "legend.frameon": False})


def quantile(xs, q):
    """Linear interpolation between order statistics (numpy's default), as the Rust side's
    `stats::quantile`, so that tables agree with `pooled.csv`."""
    xs = sorted(xs)
    pos = q * (len(xs) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


OKABE = {
    "black": "#000000", "orange": "#E69F00", "sky": "#56B4E9", "green": "#009E73",
    "yellow": "#F0E442", "blue": "#0072B2", "vermillion": "#D55E00", "purple": "#CC79A7",
}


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



# Okabe-Ito: one distinct, colour-blind-safe colour per recipe.
RECIPES = [("faithful", "#E69F00", "o"), ("paper-plus", "#0072B2", "s")]  # paper-plus: the warm-start chain
NOUN = {"door": "doors", "slider": "sliders"}


def scaling_rows(folder, domain):
    """pooled.csv of an experiment, one domain: {(agent, L): row} and the GP-UCB baseline row."""
    table = [r for r in csv.DictReader((pathlib.Path(folder) / "pooled.csv").open()) if r["domain"] == domain]
    per_l = {(r["agent"], int(r["L"])): r for r in table if r["L"] != "-"}
    gp = next((r for r in table if r["agent"] == "gp-ucb" and r["L"] == "-"), None)
    return per_l, gp


def rate(row):
    return 100 * int(row["successes"]) / int(row["count"])


def scaling(domain, out, faithful, paper_plus, labels=None, stem=None):
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    print("| recipe | L | CPP median (q25–q75) | CPP successes | NN-only | CPP-T (T = 10) |")
    print("|---|---|---|---|---|---|")
    top, ticks, gp_median, evaluated = 0.0, set(), None, None
    recipes = [(label, c, m) for label, (_, c, m) in zip(labels, RECIPES)] if labels else RECIPES
    for (name, colour, marker), folder in zip(recipes, (faithful, paper_plus)):
        if not (pathlib.Path(folder) / "pooled.csv").exists():
            print(f"({name}: no pooled.csv in {folder}; left out)", file=sys.stderr)
            continue
        per_l, gp = scaling_rows(folder, domain)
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
    a.text(0.99, 0.02, "median; band q25–q75", transform=a.transAxes, ha="right", va="bottom", fontsize=7, color="#555555")
    b.set(xscale="log", ylim=(0, 102), xlabel=f"training {NOUN[domain]} L", ylabel="success within the budget (%)")
    for ax in (a, b):
        ax.set_xticks(xt)
        ax.set_xticklabels([f"{t:,}" for t in xt])
        ax.minorticks_off()
        ax.grid(alpha=0.25, lw=0.5)
    a.legend(fontsize=7, frameon=False, loc="upper center")
    b.legend(fontsize=7, frameon=False, loc="center left", bbox_to_anchor=(0.0, 0.45))
    n, seeds = evaluated or (0, 0)
    fig.suptitle(f"{NOUN[domain].capitalize()} against L: {n} novel {NOUN[domain]} per model "
                 f"(seeds {seeds:,}+; models pooled where a run has several)", fontsize=10)
    fig.tight_layout()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stem = stem or f"{domain}-scaling"
    for ext in ("png", "svg"):
        fig.savefig(out / f"{stem}.{ext}", dpi=150)
    print(f"wrote {out}/{stem}.png/.svg")



def quartiles(v):
    return quantile(v, 0.5), quantile(v, 0.25), quantile(v, 0.75)


def pooled_table(folder):
    """The pooled rows of an experiment's pooled.csv as markdown (CPP median and quartiles,
    successes of every agent)."""
    print("| domain | agent | data | L | median (q25–q75) | successes |")
    print("|---|---|---|---|---|---|")
    with open(pathlib.Path(folder) / "pooled.csv") as f:
        for r in csv.DictReader(f):
            print(f"| {r['domain']} | {r['agent']} | {r['strategy']} | {r['L']} | {float(r['median']):g} "
                  f"({float(r['q25']):g}–{float(r['q75']):g}) | {r['successes']}/{r['count']} |")


def table(folder):
    """Pooled and per-model numbers of an experiment's unit files, as a markdown table; from
    its pooled.csv alone (no per-model column) where the units were not kept (docs/results/runs/)."""
    units = [json.loads(p.read_text()) for p in sorted((pathlib.Path(folder) / "units").glob("*.json"))]
    if not units:
        return pooled_table(folder)
    keys = sorted({(u["domain"], u["l"] or 0) for u in units if u["model"] is not None})
    print("| domain | L | CPP median (q25–q75), pooled | per model | NN-only successes | CPP-T successes |")
    print("|---|---|---|---|---|---|")
    for domain, l in keys:
        get = lambda agent: [u for u in units if u["domain"] == domain and u["l"] == l and u["agent"] == agent]
        cpp, nn, cppt = get("cpp"), get("nn-only"), get("cpp-t")
        pooled = [o["interactions"] for u in cpp for o in u["outcomes"]]
        m, a, b = quartiles(pooled)
        per = ", ".join(f"{statistics.median(o['interactions'] for o in u['outcomes']):g}" for u in sorted(cpp, key=lambda u: u["model"]))
        count = lambda us: f"{sum(o['success'] for u in us for o in u['outcomes'])}/{sum(len(u['outcomes']) for u in us)}"
        print(f"| {domain} | {l} | {m:g} ({a:g}–{b:g}) | {per} | {count(nn)} | {count(cppt)} |")
    for u in units:
        if u["model"] is None:
            m, a, b = quartiles([o["interactions"] for o in u["outcomes"]])
            print(f"baseline {u['domain']} {u['agent']}: {m:g} ({a:g}–{b:g}), {sum(o['success'] for o in u['outcomes'])}/{len(u['outcomes'])} succeed")



def read_curve(folder):
    """curve.csv of `articulate continual`: per domain, rows sorted by mechanisms."""
    rows = defaultdict(list)
    with open(os.path.join(folder, "curve.csv")) as f:
        for r in csv.DictReader(f):
            rows[r["domain"]].append({k: float(v) for k, v in r.items() if k != "domain"})
    return {d: sorted(v, key=lambda r: r["mechanisms"]) for d, v in rows.items()}


def continual(folders, labels, open_loop, out):
    """Closed loop against open loop: CPP's interactions and NN-only's zero-shot success on the
    novel mechanisms, against mechanisms met and against interactions spent on them."""
    plus = read_pooled(open_loop)
    per_mechanism = {"slider": 100, "door": 200}  # paper-plus: GP-UCB, doors + M random pulls
    strategy = {"slider": "gp-ucb", "door": "gp-ucb-random"}
    curves = [read_curve(f) for f in folders]
    colours = [OKABE["vermillion"], OKABE["blue"], OKABE["purple"], OKABE["orange"]]
    for domain in ["slider", "door"]:
        if not any(domain in c for c in curves):
            continue
        fig, axes = plt.subplots(2, 2, figsize=(8.4, 6.0), sharey="row")
        cpp = {int(l): v for l, v in plus.get((domain, "cpp", strategy[domain]), {}).items() if l != "-"}
        nn = {int(l): v for l, v in plus.get((domain, "nn-only", strategy[domain]), {}).items() if l != "-"}
        ls = sorted(cpp)
        gp = plus.get((domain, "gp-ucb", "-"), {}).get("-")
        for col, (xlabel, x_open) in enumerate([("mechanisms met", lambda l: l), ("interactions spent", lambda l: l * per_mechanism[domain])]):
            ax, bx = axes[0][col], axes[1][col]
            xo = [x_open(l) for l in ls]
            ax.plot(xo, [cpp[l]["median"] for l in ls], "s--", color=OKABE["black"], ms=3.5, lw=1.2, label="open loop (paper-plus, 5 models)")
            ax.fill_between(xo, [cpp[l]["q25"] for l in ls], [cpp[l]["q75"] for l in ls], color=OKABE["black"], alpha=0.08)
            bx.plot(xo, [nn[l]["successes"] / nn[l]["count"] for l in ls], "s--", color=OKABE["black"], ms=3.5, lw=1.2)
            for c, label, colour in zip(curves, labels, colours):
                if domain not in c:
                    continue
                rows = c[domain]
                x = [r["mechanisms"] if col == 0 else r["interactions_spent"] for r in rows]
                ax.plot(x, [r["cpp_median"] for r in rows], "o-", color=colour, ms=3.5, lw=1.6, label=label)
                ax.fill_between(x, [r["cpp_q25"] for r in rows], [r["cpp_q75"] for r in rows], color=colour, alpha=0.15)
                bx.plot(x, [r["nn_only_success_rate"] for r in rows], "o-", color=colour, ms=3.5, lw=1.6)
            if gp:
                ax.axhline(gp["median"], color=OKABE["green"], lw=1, ls=":", label="GP-UCB (no prior)")
            bx.set_xlabel(xlabel)
            bx.set_ylim(0, 1.02)
            ax.set_ylim(0, 101 if domain == "door" else 25)
        axes[0][0].set_ylabel("CPP: interactions to success\n(median, 25-75 %)")
        axes[1][0].set_ylabel("NN-only success\n(zero-shot)")
        axes[0][0].legend(fontsize=7, frameon=False)
        fig.suptitle(f"{NOUN[domain].capitalize()}: the closed loop against the open loop (test seeds)", fontsize=10)
        fig.tight_layout()
        save(fig, out, f"continual-{domain}")


def coverage_cells(results, domain):
    """Cells of the action space an interaction list touches: sliders 12 pitch bins x the sign of
    the motion, doors 12 hinge pitches x 3 radii x two halves of the angle."""
    cells = set()
    for x in results:
        a = x["action"]
        if a["policy"] != ("Prismatic" if domain == "slider" else "Revolute"):
            continue
        p = a["params"]
        if domain == "slider":
            cells.add((int((p[0] + math.pi) / (math.pi / 12)), p[1] > 0))
        else:
            cells.add((int(p[0] / (2 * math.pi / 12)), int((p[1] - 0.055) / (0.095 / 3)), p[2] < -0.785))
    return len(cells)


def coverage(domain, stream, collect_log, count):
    """Interactions per mechanism, cells touched and the share of samples above half the
    mechanism's best motion (its best in the open-loop data of the same seed): the closed loop's
    stream file against `articulate collect`'s log."""
    def lines(path):
        with open(path) as f:
            return [json.loads(l) for l in f if l.strip()]
    closed = lines(stream)[:count]
    opened = sorted(lines(collect_log), key=lambda r: r["index"])[:count]
    best = [max(x["net_motion"] for x in o["results"]) for o in opened]
    matched = "Prismatic" if domain == "slider" else "Revolute"
    for name, recs in (("closed loop", closed), ("open loop", opened)):
        n, cells, good = [], [], []
        for r, b in zip(recs, best):
            motions = [x["net_motion"] / b for x in r["results"] if x["action"]["policy"] == matched]
            n.append(len(motions))
            cells.append(coverage_cells(r["results"], domain))
            good.append(sum(m > 0.5 for m in motions) / max(1, len(motions)))
        print(f"{domain} {name}: {statistics.median(n):.0f} interactions per mechanism (median), "
              f"{statistics.median(cells):.0f} cells, {statistics.mean(good):.0%} of samples above half the best")


def image_pairs(reference, randomised, out, name="randomised-images", per_domain=8):
    """Randomised context images beside their reference twins: for each domain, `per_domain`
    seeds as (reference, randomised) pairs, from `articulate render --count` folders."""
    from matplotlib.image import imread
    pairs = []
    for domain in ("slider", "door"):
        names = sorted(glob.glob(os.path.join(reference, f"{domain}-*.png")),
                       key=lambda f: int(f.rsplit("-", 1)[1][:-4]))[:per_domain]
        pairs += [(domain, os.path.basename(f)) for f in names]
    cols = 8
    rows = math.ceil(len(pairs) * 2 / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(cols * 1.25, rows * 1.6))
    for ax in axes.flat:
        ax.axis("off")
    for k, (domain, f) in enumerate(pairs):
        seed = f.rsplit("-", 1)[1][:-4]
        for j, (folder, label) in enumerate(((reference, "reference"), (randomised, "randomised"))):
            ax = axes.flat[2 * k + j]
            ax.imshow(imread(os.path.join(folder, f)), interpolation="nearest")
            ax.set_title(f"{domain} {seed}\n{label}", fontsize=6)
    fig.tight_layout(pad=0.3)
    save(fig, out, name, dpi=200)


def contact_sheet(folders, out, name, before=None, keypoints=False):
    """Every image of `articulate render --count` folders with its least colour contrast (ΔE*ab,
    from the folder's contrast.csv); with `before` (folders of the same seeds rendered without
    the floor) each title also gives the contrast the image had there, and redrawn images are
    marked; with `keypoints` the simulator's supervised points of each image (keypoints.csv: the
    handle as a cross, the axis's ends joined by a line) are drawn on it."""
    from matplotlib.image import imread
    def rows(folder, table="contrast.csv"):
        with open(os.path.join(folder, table)) as f:
            return {r["file"]: r for r in csv.DictReader(f)}
    points = {}
    for folder in folders if keypoints else []:
        points.update({(folder, k): v for k, v in rows(folder, "keypoints.csv").items()})
    cells = [(folder, r) for folder in folders for r in rows(folder).values()]
    old = {}
    for folder in before or []:
        old.update(rows(folder))
    cols = 8
    fig, axes = plt.subplots(math.ceil(len(cells) / cols), cols, figsize=(cols * 1.25, math.ceil(len(cells) / cols) * 1.55))
    for ax in axes.flat:
        ax.axis("off")
    for ax, (folder, r) in zip(axes.flat, cells):
        ax.imshow(imread(os.path.join(folder, r["file"])), interpolation="nearest")
        if (folder, r["file"]) in points:
            k = {key: float(v) for key, v in points[(folder, r["file"])].items() if key.endswith(("_col", "_row"))}
            ax.plot([k["axis_a_col"], k["axis_b_col"]], [k["axis_a_row"], k["axis_b_row"]], "-o", color="#00e5ff", ms=2, lw=0.8)
            ax.plot([k["handle_col"]], [k["handle_row"]], "x", color="#ff2bd6", ms=5, mew=1.2)
        title = f"{r['kind']} {r['seed']}\nΔE {float(r['delta_e']):.0f}"
        if r["file"] in old:
            was = float(old[r["file"]]["delta_e"])
            title += f" (was {was:.0f})" if abs(was - float(r["delta_e"])) > 0.01 else ""
        ax.set_title(title, fontsize=6)
    fig.tight_layout(pad=0.3)
    save(fig, out, name, dpi=200)


def image_worth(images, blind, out, name="image-worth"):
    """How much of CPP's gain is the image: CPP, πBO and the fitted CPP of an experiment with
    images (pooled.csv) against the pre-trained GP of the same data without them (another
    run's pooled.csv, `pretrained-gp`) and the fitted GP with no prior, per L and domain."""
    a, b = read_pooled(images), read_pooled(blind)
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.2))
    for ax, domain in zip(axes, ("slider", "door")):
        strategy = next(k[2] for k in a if k[0] == domain and k[1] == "cpp")
        fitted = (b.get((domain, "gp-ucb-fitted", "-")) or a.get((domain, "gp-ucb-fitted", "-")))["-"]
        ax.axhline(fitted["median"], color=OKABE["vermillion"], lw=1.2, label="GP-UCB, fitted kernel (no prior)")
        ax.axhspan(fitted["q25"], fitted["q75"], color=OKABE["vermillion"], alpha=0.12, lw=0)
        for k, (rows, agent, label, colour) in enumerate(((b, "pretrained-gp", "pre-trained GP (no image)", "black"),
                                                          (a, "cpp", "CPP", "sky"), (a, "cpp-fitted", "cpp-fitted", "orange"),
                                                          (a, "pibo", "πBO", "green"))):
            ls, m, lo, hi = series(rows, (domain, agent, strategy), "interactions")
            if len(ls):
                ax.errorbar(ls + (k - 1.5) * 1.2, m, yerr=[m - lo, hi - m], fmt="o-", ms=3.5, lw=1.0, capsize=2,
                            elinewidth=0.8, color=OKABE[colour], label=label)
        ax.set_xlabel("training mechanisms L")
        ax.set_ylabel("interactions to success")
        ax.set_title(f"{NOUN[domain]}: 5 models × 50 test mechanisms")
    axes[1].legend(fontsize=7, frameon=False, loc="upper right")
    fig.tight_layout()
    save(fig, out, name)


FITTED_TIERS = [("best", "best"), ("paper-plus-L100", "paper-plus\nL = 100"), ("faithful-L100", "faithful\nL = 100"),
                ("realistic-L100", "realistic\nL = 100")]
FITTED_AGENTS = [("cpp", "CPP (reference)", "sky"), ("cpp-fitted", "cpp-fitted", "orange"),
                 ("pibo", "πBO (pibo)", "green"), ("pibo-fixed", "πBO, fixed kernel", "purple")]


def fitted(folder, out):
    """Each shipped prior tier under each way of using it, against the GP without a prior
    (fixed and fitted kernel): interactions to success, median and 25-75 %, 50 test mechanisms."""
    def per(name):
        with open(os.path.join(folder, f"{name}.json")) as f:
            return [m["interactions"] for m in json.load(f)["per_mechanism"]]
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.2), sharey=False)
    for ax, domain in zip(axes, ("slider", "door")):
        for name, label, colour, style in (("gp-ucb", "GP-UCB (fixed kernel)", "black", ":"),
                                           ("gp-ucb-fitted", "GP-UCB, fitted kernel", "vermillion", "-")):
            v = per(f"{name}-{domain}")
            ax.axhline(quantile(v, 0.5), color=OKABE[colour], ls=style, lw=1.2, label=label)
            if name == "gp-ucb-fitted":
                ax.axhspan(quantile(v, 0.25), quantile(v, 0.75), color=OKABE[colour], alpha=0.12, lw=0)
        for k, (agent, label, colour) in enumerate(FITTED_AGENTS):
            xs, m, lo, hi = [], [], [], []
            for t, (tier, _) in enumerate(FITTED_TIERS):
                v = per(f"{agent}-{tier}-{domain}")
                xs.append(t + (k - 1.5) * 0.17)
                m.append(quantile(v, 0.5)); lo.append(quantile(v, 0.25)); hi.append(quantile(v, 0.75))
            m, lo, hi = np.array(m), np.array(lo), np.array(hi)
            ax.errorbar(xs, m, yerr=[m - lo, hi - m], fmt="o", ms=4, capsize=2.5, elinewidth=1.0, color=OKABE[colour], label=label)
        ax.set_xticks(range(len(FITTED_TIERS)), [t[1] for t in FITTED_TIERS])
        ax.set_title(f"{NOUN[domain]}, 50 test mechanisms")
        ax.set_ylabel("interactions to success")
        ax.set_ylim(*((-0.5, 20) if domain == "slider" else (-2, 102)))
    axes[1].legend(loc="upper left", fontsize=7)
    save(fig, out, "fitted-baselines")


def bootstrap_ci(diff, seeds, resamples, seed=0):
    """The 95 % bootstrap interval of `diff(sample)` over `seeds` resampled with replacement
    (a fresh generator from `seed` each time, so every table cell is reproducible alone)."""
    import random
    rng = random.Random(seed)
    boot = sorted(diff([rng.choice(seeds) for _ in seeds]) for _ in range(resamples))
    return boot[int(0.025 * resamples)], boot[int(0.975 * resamples) - 1]


def paired(a_path, b_path, resamples=10000, seed=0):
    """The median difference of interactions to success, A − B, on the same mechanisms (seeds
    checked), with its paired bootstrap 95 % CI (mechanisms resampled with replacement)."""
    def per(path):
        with open(path) as f:
            return {m["seed"]: m["interactions"] for m in json.load(f)["per_mechanism"]}
    a, b = per(a_path), per(b_path)
    if sorted(a) != sorted(b):
        sys.exit(f"{a_path} and {b_path} are not the same mechanisms")
    seeds = sorted(a)
    def diff(sample):
        return quantile([a[s] for s in sample], 0.5) - quantile([b[s] for s in sample], 0.5)
    lo, hi = bootstrap_ci(diff, seeds, resamples, seed)
    print(f"{diff(seeds):+g} (CI {lo:+g} to {hi:+g})  {os.path.basename(a_path)} − {os.path.basename(b_path)}, {len(seeds)} mechanisms")


def protocol_paired(folder, baseline, agents, resamples=2000, seed=0):
    """Per domain, agent and L of an experiment folder (its results.csv): the median difference
    to a baseline on the same mechanisms (all models' sessions pooled, the baseline's session of
    each mechanism once per model) and its bootstrap 95 % CI, mechanisms resampled with
    replacement."""
    runs = {}
    with open(os.path.join(folder, "results.csv")) as f:
        for r in csv.DictReader(f):
            key = (r["domain"], r["agent"], r["L"] or "-")
            runs.setdefault(key, {}).setdefault(r["model"] or "-", {})[int(r["seed"])] = float(r["interactions"])
    # The L the folder holds (the protocol's ten, or fewer: e.g. paper-plus-recipe's two).
    ls = sorted({int(k[2]) for k in runs if k[2] != "-"})
    print("| domain | agent | " + " | ".join(f"L = {l}" for l in ls) + " |")
    print("|---" * (len(ls) + 2) + "|")
    for domain in sorted({k[0] for k in runs}):
        base = runs[(domain, baseline, "-")]["-"]
        seeds = sorted(base)
        for agent in agents:
            cells = []
            for l in ls:
                models = list(runs[(domain, agent, str(l))].values())
                def diff(sample):
                    return (quantile([m[s] for s in sample for m in models], 0.5)
                            - quantile([base[s] for s in sample for _ in models], 0.5))
                lo, hi = bootstrap_ci(diff, seeds, resamples, seed)
                cells.append(f"{diff(seeds):+g} ({lo:+g} to {hi:+g})")
            print(f"| {domain} | {agent} | " + " | ".join(cells) + " |")


def protocol_compare(folder_a, folder_b, agents, resamples=2000, seed=0, b_agent=None):
    """Two experiment folders on the same evaluation seeds (e.g. two recipes): per domain, agent
    and L, the median interactions of A minus B (each pooled over its models, mechanisms
    resampled with replacement for the bootstrap 95 % CI) and each side's success rate. With
    `b_agent`, every agent of A is set against that one agent of B (e.g. CPP against the
    pre-trained GP of a run without images)."""
    def load(folder):
        runs = {}
        with open(os.path.join(folder, "results.csv")) as f:
            for r in csv.DictReader(f):
                key = (r["domain"], r["agent"], r["L"] or "-")
                runs.setdefault(key, {}).setdefault(r["model"] or "-", {})[int(r["seed"])] = (
                    float(r["interactions"]), r["success"] in ("true", "True", "1"))
        return runs
    a, b = load(folder_a), load(folder_b)
    ls = sorted({int(k[2]) for k in a if k[2] != "-"})
    print(f"A = {folder_a}, B = {folder_b}: median A − B (95 % CI); success A / B")
    print("| domain | agent | " + " | ".join(f"L = {l}" for l in ls) + " |")
    print("|---" * (len(ls) + 2) + "|")
    for domain in sorted({k[0] for k in a}):
        for agent in agents:
            cells = []
            for l in ls:
                ma, mb = list(a[(domain, agent, str(l))].values()), list(b[(domain, b_agent or agent, str(l))].values())
                seeds = sorted(ma[0])
                if any(sorted(m) != seeds for m in ma + mb):
                    sys.exit(f"{domain} {agent} L={l}: the folders are not the same mechanisms")
                def diff(sample):
                    return (quantile([m[s][0] for s in sample for m in ma], 0.5)
                            - quantile([m[s][0] for s in sample for m in mb], 0.5))
                lo, hi = bootstrap_ci(diff, seeds, resamples, seed)
                rate = lambda ms: 100 * sum(m[s][1] for m in ms for s in seeds) / (len(ms) * len(seeds))
                cells.append(f"{diff(seeds):+g} ({lo:+g} to {hi:+g}); {rate(ma):.0f} / {rate(mb):.0f} %")
            print(f"| {domain} | {agent} | " + " | ".join(cells) + " |")


def continual_units(folder, eval_seed):
    """A closed loop's evaluations on the seeds from `eval_seed`, keyed by (domain, mechanisms
    met) (`units/DOMAIN-afterK-evalS.json`)."""
    units = {}
    for path in glob.glob(os.path.join(folder, "units", f"*-after*-eval{eval_seed}.json")):
        with open(path) as f:
            u = json.load(f)
        units[(u["domain"], u["mechanisms"])] = u
    return units


def continual_mcnemar(folder_a, folder_b, mechanisms, eval_seeds, agent="nn_only"):
    """Two closed loops after `mechanisms` stream mechanisms, paired per evaluation mechanism
    (every seed set in `eval_seeds` pooled): how many each opens with `agent`, how many only one
    opens, and McNemar's exact two-sided p on those."""
    print(f"A = {folder_a}, B = {folder_b}, after {mechanisms} mechanisms, {agent}, evaluation seeds from {eval_seeds}")
    print("| domain | opened A / B | only A / only B | McNemar p |")
    print("|---|---|---|---|")
    units = {s: (continual_units(folder_a, s), continual_units(folder_b, s)) for s in eval_seeds}
    domains = set.intersection(*({k[0] for k in ua} & {k[0] for k in ub} for ua, ub in units.values()))
    for domain in sorted(domains):
        won_a, won_b = {}, {}
        for s, (ua, ub) in units.items():
            key = (domain, mechanisms)
            if key not in ua or key not in ub:
                sys.exit(f"{domain}: no evaluation after {mechanisms} mechanisms on seeds from {s} in both folders")
            won_a.update({(s, o[agent]["seed"]): o[agent]["success"] for o in ua[key]["outcomes"]})
            won_b.update({(s, o[agent]["seed"]): o[agent]["success"] for o in ub[key]["outcomes"]})
        if sorted(won_a) != sorted(won_b):
            sys.exit(f"{domain}: the folders are not the same evaluation mechanisms")
        only_a = sum(won_a[k] and not won_b[k] for k in won_a)
        only_b = sum(won_b[k] and not won_a[k] for k in won_a)
        n, k = only_a + only_b, min(only_a, only_b)
        p = min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n) if n else 1.0
        print(f"| {domain} | {sum(won_a.values())} / {sum(won_b.values())} | {only_a} / {only_b} | {p:.3g} |")


def continual_compare(folder_a, folder_b, eval_seed, resamples=2000, seed=0):
    """Two closed loops (continual runs) judged on the same evaluation seeds: per domain and
    retrain, CPP's median interactions A − B with its paired bootstrap 95 % CI (evaluation
    mechanisms resampled with replacement), NN-only and CPP-T successes, the interactions each
    loop had spent and its retrain's seconds where that run retrained (from
    `units/DOMAIN-afterK-evalS.json`)."""
    a, b = continual_units(folder_a, eval_seed), continual_units(folder_b, eval_seed)
    # The domains both loops ran (e.g. a door-only validation loop against the whole one).
    shared = {k[0] for k in a} & {k[0] for k in b}
    a, b = ({k: v for k, v in u.items() if k[0] in shared} for u in (a, b))
    if not a or sorted(a) != sorted(b):
        sys.exit(f"{folder_a} and {folder_b} hold different retrains for eval seed {eval_seed}")
    print(f"A = {folder_a}, B = {folder_b}, evaluation seeds from {eval_seed}")
    print("| domain | mechanisms | CPP A − B (95 % CI) | CPP A / B | NN-only A / B | CPP-T A / B | interactions spent A / B | retrain s A / B |")
    print("|---|---|---|---|---|---|---|---|")
    for key in sorted(a):
        ua, ub = a[key], b[key]
        pa = {o["cpp"]["seed"]: o for o in ua["outcomes"]}
        pb = {o["cpp"]["seed"]: o for o in ub["outcomes"]}
        if sorted(pa) != sorted(pb):
            sys.exit(f"{key}: the folders are not the same evaluation mechanisms")
        seeds = sorted(pa)
        med = lambda p, sample: quantile([p[s]["cpp"]["interactions"] for s in sample], 0.5)
        diff = lambda sample: med(pa, sample) - med(pb, sample)
        lo, hi = bootstrap_ci(diff, seeds, resamples, seed)
        wins = lambda p, agent: sum(p[s][agent]["success"] for s in seeds)
        # A unit judged again on other seeds did not retrain: it records 0 s.
        secs = lambda u: f"{u['train_seconds']:.1f}" if u["train_seconds"] > 0 else "—"
        print(f"| {key[0]} | {key[1]} | {diff(seeds):+g} ({lo:+g} to {hi:+g}) | {med(pa, seeds):g} / {med(pb, seeds):g} "
              f"| {wins(pa, 'nn_only')} / {wins(pb, 'nn_only')} | {wins(pa, 'cpp_t')} / {wins(pb, 'cpp_t')} "
              f"| {ua['interactions_spent']} / {ub['interactions_spent']} | {secs(ua)} / {secs(ub)} |")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    a = sub.add_parser("paper", help="regret vs L, NN-only vs CPP-T (and the door-data and prior-map figures)")
    a.add_argument("--out", default="docs/results/figures")
    a.add_argument("--faithful", default="docs/results/runs/paper/pooled.csv")
    a.add_argument("--plus", default="docs/results/runs/paper-plus/pooled.csv")
    a.add_argument("--door-data", nargs="*", default=[])
    a.add_argument("--maps", default=None)
    s = sub.add_parser("scaling", help="CPP, NN-only and CPP-T against L, two recipes")
    s.add_argument("domain", choices=sorted(NOUN))
    s.add_argument("faithful")
    s.add_argument("paper_plus")
    s.add_argument("--out", default="docs/results/figures")
    s.add_argument("--labels", nargs=2, default=None, help="names of the two folders' lines (default: faithful, paper-plus)")
    s.add_argument("--name", default=None, help="file name without extension (default: DOMAIN-scaling)")
    c = sub.add_parser("continual", help="closed loop (continual runs) against the open loop (paper-plus)")
    c.add_argument("folders", nargs="+")
    c.add_argument("--labels", nargs="*", default=None)
    c.add_argument("--open", default="docs/results/runs/paper-plus/pooled.csv")
    c.add_argument("--out", default="docs/results/figures")
    v = sub.add_parser("coverage", help="what a closed loop's data hold against open-loop data of the same seeds")
    v.add_argument("domain", choices=sorted(NOUN))
    v.add_argument("stream", help="stream/DOMAIN.jsonl of an articulate continual run")
    v.add_argument("collect_log", help="collect-log.jsonl of articulate collect on the same seeds")
    v.add_argument("--count", type=int, default=100)
    r = sub.add_parser("images", help="randomised context images beside their reference twins")
    r.add_argument("reference", help="folder of articulate render --count (reference style)")
    r.add_argument("randomised", help="the same seeds rendered with [render] randomise")
    r.add_argument("--out", default="docs/results/figures")
    k = sub.add_parser("contact", help="render --count folders as one sheet, each image with its colour contrast")
    k.add_argument("folders", nargs="+")
    k.add_argument("--before", nargs="*", default=None, help="the same seeds without the contrast floor")
    k.add_argument("--name", default="randomised-visible")
    k.add_argument("--keypoints", action="store_true", help="draw each image's keypoints.csv (the supervised points)")
    k.add_argument("--out", default="docs/results/figures")
    w = sub.add_parser("image-worth", help="CPP and πBO against the pre-trained GP without the image, per L")
    w.add_argument("images", help="pooled.csv of the run with images (e.g. paper-plus-fitted)")
    w.add_argument("blind", help="pooled.csv of the same protocol's pretrained-gp run")
    w.add_argument("--name", default="image-worth")
    w.add_argument("--out", default="docs/results/figures")
    f = sub.add_parser("fitted", help="the shipped prior tiers under each agent against the fitted GP (fitted-gp.md)")
    f.add_argument("--runs", default="docs/results/runs/fitted-gp-portable")
    f.add_argument("--out", default="docs/results/figures")
    t = sub.add_parser("table", help="pooled and per-model markdown table of an experiment folder")
    t.add_argument("folder")
    d = sub.add_parser("paired", help="median difference A − B of two evaluate JSONs on the same mechanisms, paired bootstrap CI")
    d.add_argument("a")
    d.add_argument("b")
    d.add_argument("--resamples", type=int, default=10000)
    e = sub.add_parser("protocol-paired", help="each agent at each L of an experiment folder against a baseline, bootstrap CIs")
    e.add_argument("folder")
    e.add_argument("--baseline", default="gp-ucb-fitted")
    e.add_argument("--agents", default="cpp,cpp-fitted,pibo")
    g = sub.add_parser("protocol-compare", help="two experiment folders on the same seeds (two recipes): A − B per agent and L")
    g.add_argument("a")
    g.add_argument("b")
    g.add_argument("--agents", default="cpp,nn-only,cpp-t")
    g.add_argument("--b-agent", default=None, help="set every agent of A against this agent of B")
    h = sub.add_parser("continual-compare", help="two closed loops on the same evaluation seeds: A − B per retrain")
    h.add_argument("a")
    h.add_argument("b")
    h.add_argument("--eval-seed", type=int, default=1000000)
    m = sub.add_parser("continual-mcnemar", help="two closed loops' zero-shot successes paired per mechanism (McNemar)")
    m.add_argument("a")
    m.add_argument("b")
    m.add_argument("--mechanisms", type=int, default=100)
    m.add_argument("--eval-seeds", type=int, nargs="+", default=[1000000])
    m.add_argument("--agent", default="nn_only", choices=["cpp", "nn_only", "cpp_t"])
    args = p.parse_args()
    if args.what == "continual-compare":
        return continual_compare(args.a, args.b, args.eval_seed)
    if args.what == "continual-mcnemar":
        return continual_mcnemar(args.a, args.b, args.mechanisms, args.eval_seeds, args.agent)
    if args.what == "paired":
        return paired(args.a, args.b, args.resamples)
    if args.what == "protocol-paired":
        return protocol_paired(args.folder, args.baseline, args.agents.split(","))
    if args.what == "protocol-compare":
        return protocol_compare(args.a, args.b, args.agents.split(","), b_agent=args.b_agent)
    if args.what not in ("table", "coverage"):
        _plotting()
    if args.what == "paper":
        faithful, plus = read_pooled(args.faithful), read_pooled(args.plus)
        regret_vs_l(faithful, plus, args.out)
        nn_vs_cpp_t(faithful, plus, args.out)
        if args.door_data:
            door_histograms(args.door_data, args.out)
        if args.maps:
            prior_maps(args.maps, args.out)
    elif args.what == "continual":
        labels = args.labels or [os.path.basename(f.rstrip("/")) for f in args.folders]
        continual(args.folders, labels, args.open, args.out)
    elif args.what == "coverage":
        coverage(args.domain, args.stream, args.collect_log, args.count)
    elif args.what == "fitted":
        fitted(args.runs, args.out)
    elif args.what == "image-worth":
        image_worth(args.images, args.blind, args.out, args.name)
    elif args.what == "contact":
        contact_sheet(args.folders, args.out, args.name, args.before, args.keypoints)
    elif args.what == "images":
        image_pairs(args.reference, args.randomised, args.out)
    elif args.what == "scaling":
        scaling(args.domain, args.out, args.faithful, args.paper_plus, args.labels, args.name)
    else:
        table(args.folder)


if __name__ == "__main__":
    main()
