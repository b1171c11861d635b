#!/usr/bin/env python3
"""Figures of the symmetry-augmentation study (docs/RESULTS.md, "Zero-shot CPP").

    .venv/bin/python -m pip install matplotlib   # once; only this script needs it
    .venv/bin/python scripts/plot_study.py runs/augment docs/zero-shot

Reads the per-epoch CSVs that `articulate train` writes beside each checkpoint and the
`evaluate --json` files of scripts/augment_study.sh; writes PNG and SVG.
"""
import csv
import json
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Okabe-Ito, colour-blind safe.
COLOURS = {"faithful": "#000000", "noaug100c": "#E69F00", "aug100cn": "#56B4E9", "aug100c": "#0072B2", "aug200cn": "#0072B2"}
LABELS = {
    "faithful": "faithful (10 epochs, no augmentation)",
    "noaug100c": "100 epochs, cosine, no augmentation",
    "aug100cn": "100 epochs, cosine, symmetry augmentation",
    "aug100c": "100 epochs, cosine, symmetry augmentation",
    "aug200cn": "200 epochs, cosine, symmetry augmentation",
}


def curves(root: pathlib.Path, domain: str, names, out: pathlib.Path) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=150)
    for name in names:
        path = root / f"{domain}-100" / f"{name}.csv"
        if not path.exists():
            continue
        rows = [r for r in csv.DictReader(path.open()) if r["validation_loss"] != "NaN"]
        e = [int(r["epoch"]) for r in rows]
        c = COLOURS.get(name, "#009E73")
        ax.plot(e, [float(r["train_loss"]) for r in rows], "--", color=c, lw=1.4)
        ax.plot(e, [float(r["validation_loss"]) for r in rows], "-", color=c, lw=2.0, label=LABELS.get(name, name))
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (m²)")
    ax.set_title(f"{domain}s, L = 100: validation (solid) and training (dashed) MSE")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, frameon=False)
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(out / f"learning-curves-{domain}.{ext}")
    plt.close(fig)


def outcome(path: pathlib.Path):
    d = json.loads(path.read_text())
    s = d["summary"]
    return s["median"], s["q25"], s["q75"], sum(o["success"] for o in d["per_mechanism"]), len(d["per_mechanism"])


def bars(root: pathlib.Path, out: pathlib.Path) -> None:
    """CPP interactions (median, quartiles) and NN-only / CPP-T successes per seed set."""
    sets = [("900000", "validation"), ("1000000", "test 1"), ("2000000", "test 2")]
    recipes = {"slider": ["faithful", "aug200cn"], "door": ["faithful", "aug100c"]}
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=150)
    for ax, (domain, names) in zip(axes, recipes.items()):
        x = 0
        ticks, labels = [], []
        for seeds, set_name in sets:
            folder = root / f"{domain}-100" / f"eval-{seeds}"
            entries = [("GP-UCB (no prior)", folder / "gp-ucb.json", "#999999")] + [
                ("CPP, faithful prior (10 epochs)" if n == "faithful" else "CPP, shipped symmetry-augmented prior",
                 folder / f"{n}-cpp.json", COLOURS[n])
                for n in names
            ]
            for label, path, colour in entries:
                if not path.exists():
                    continue
                med, q25, q75, _, _ = outcome(path)
                ax.bar(x, med, color=colour, width=0.8, label=label if seeds == "900000" and domain == "slider" else None)
                ax.errorbar(x, med, yerr=[[med - q25], [q75 - med]], color="#555555", capsize=3, lw=1)
                x += 1
            ticks.append(x - 2)
            labels.append(set_name)
            x += 1
        ax.set_xticks(ticks, labels)
        ax.set_ylabel("interactions to success (median, q25–q75)")
        ax.set_title(f"{domain}s, L = 100, 50 novel mechanisms per set")
        ax.grid(True, axis="y", alpha=0.3)
    fig.legend(loc="upper center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    for ext in ("png", "svg"):
        fig.savefig(out / f"cpp-by-seed-set.{ext}")
    plt.close(fig)


def main() -> None:
    root, out = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    curves(root, "slider", ["faithful", "noaug100c", "aug100cn", "aug200cn"], out)
    curves(root, "door", ["faithful", "aug100c"], out)
    bars(root, out)


if __name__ == "__main__":
    main()
