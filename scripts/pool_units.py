#!/usr/bin/env python3
"""Pooled and per-model numbers of an experiment's unit files (standard library only).

    python3 scripts/pool_units.py runs/experiments/paper-plus-lite
"""
import json
import pathlib
import statistics
import sys

from quantiles import quantile


def quartiles(v):
    return quantile(v, 0.5), quantile(v, 0.25), quantile(v, 0.75)


def main() -> None:
    units = [json.loads(p.read_text()) for p in sorted((pathlib.Path(sys.argv[1]) / "units").glob("*.json"))]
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


if __name__ == "__main__":
    main()
