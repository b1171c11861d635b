#!/usr/bin/env python3
"""Pools `articulate evaluate --json` files of several models (standard library only).

    python3 scripts/pool_evaluations.py runs/mixed/door-100/eval-1000000 cpp cpp-t nn-only

For each agent, the files m*-AGENT.json of the folder: the pooled interactions median
(q25–q75, linear interpolation as numpy's default), successes and final-regret median.
"""
import json
import pathlib
import sys

from quantiles import quantile


def main() -> None:
    folder = pathlib.Path(sys.argv[1])
    print("| agent | models | interactions median (q25–q75) | successes | final regret median |")
    print("|---|---|---|---|---|")
    for agent in sys.argv[2:]:
        files = sorted(folder.glob(f"m[0-9]*-{agent}.json"))
        per = [o for f in files for o in json.loads(f.read_text())["per_mechanism"]]
        n = [o["interactions"] for o in per]
        r = quantile([o["final_regret"] for o in per], 0.5)
        succ = sum(o["success"] for o in per)
        print(
            f"| {agent} | {len(files)} | {quantile(n, 0.5):g} ({quantile(n, 0.25):g}–{quantile(n, 0.75):g}) "
            f"| {succ}/{len(per)} ({100 * succ / max(len(per), 1):.0f} %) | {0.0 if abs(r) < 0.005 else r:.2f} |"
        )


if __name__ == "__main__":
    main()
