#!/usr/bin/env python3
"""Door data scaling (docs/RESULTS.md, "Doors at L = 1,000"): CPP interactions (median and
quartiles) and NN-only / CPP-T success rates against L for the symmetry recipe, on the
validation seeds, with GP-UCB for reference.

    .venv/bin/python scripts/plot_door_scaling.py runs/augment docs/zero-shot

Reads scripts/augment_study.sh's evaluate files: DOMAIN-L/eval-900000/NAME-{cpp,cpp-t,nn-only}.json.
"""
import json
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

RUNS = {100: "door-100/eval-900000/aug100c", 300: "door-300/eval-900000/plus100", 1000: "door-1000/eval-900000/plus100"}


def outcomes(path):
    return json.loads(pathlib.Path(path).read_text())["per_mechanism"]


def main(root, out):
    root, out = pathlib.Path(root), pathlib.Path(out)
    ls = sorted(RUNS)
    cpp = [[o["interactions"] for o in outcomes(root / f"{RUNS[l]}-cpp.json")] for l in ls]
    rate = lambda agent: [100 * np.mean([o["success"] for o in outcomes(root / f"{RUNS[l]}-{agent}.json")]) for l in ls]
    gp = [o["interactions"] for o in outcomes(root / "door-100/eval-900000/gp-ucb.json")]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    q = np.array([np.percentile(v, [25, 50, 75]) for v in cpp])
    a.fill_between(ls, q[:, 0], q[:, 2], color="#0072B2", alpha=0.25, lw=0)
    a.plot(ls, q[:, 1], "o-", color="#0072B2", label="CPP (median, 25–75 %)")
    a.axhline(np.median(gp), color="#E69F00", ls="--", label=f"GP-UCB, no prior ({np.median(gp):g})")
    a.set(xscale="log", xlabel="training mechanisms L", ylabel="interactions to success", ylim=(0, 40), xticks=ls)
    a.set_xticklabels([str(l) for l in ls])
    a.legend(frameon=False, fontsize=8)
    b.plot(ls, rate("cpp-t"), "s-", color="#009E73", label="CPP-T (T = 10)")
    b.plot(ls, rate("nn-only"), "^-", color="#CC79A7", label="NN-only (zero-shot)")
    b.set(xscale="log", xlabel="training mechanisms L", ylabel="success rate (%)", ylim=(0, 100), xticks=ls)
    b.set_xticklabels([str(l) for l in ls])
    b.legend(frameon=False, fontsize=8)
    fig.suptitle("Doors: the symmetry recipe against L (50 validation doors, seeds 900,000+)", fontsize=10)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    for ext in ("png", "svg"):
        fig.savefig(out / f"door-scaling.{ext}", dpi=150)


if __name__ == "__main__":
    main(*sys.argv[1:3])
