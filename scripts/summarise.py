#!/usr/bin/env python3
"""One markdown row per `articulate evaluate --json` file of a folder (standard library only).

    python3 scripts/summarise.py runs/augment/slider-100/eval-900000
"""
import json
import pathlib
import sys


def row(path: pathlib.Path) -> str:
    out = json.loads(path.read_text())
    per = out["per_mechanism"]
    s = out["summary"]
    succ = sum(1 for o in per if o["success"])
    regrets = sorted(o["final_regret"] for o in per)
    med_regret = regrets[len(regrets) // 2] if regrets else float("nan")
    med_regret = 0.0 if abs(med_regret) < 0.005 else med_regret  # no "-0.00"
    return (
        f"| {path.stem} | {s['median']:g} ({s['q25']:g}–{s['q75']:g}) | {succ}/{len(per)} "
        f"| {med_regret:.2f} | {s['capped']} |"
    )


def main() -> None:
    folder = pathlib.Path(sys.argv[1])
    print(f"{folder}:")
    print("| run | interactions median (q25–q75) | successes | final regret median | capped |")
    print("|---|---|---|---|---|")
    for path in sorted(folder.glob("*.json")):
        if "summary" in (out := json.loads(path.read_text())) and "median" in out["summary"]:
            print(row(path))  # evaluate files only (diagnose writes JSON too)


if __name__ == "__main__":
    main()
