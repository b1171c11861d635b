#!/usr/bin/env python3
"""Where door tests miss: each mechanism's final tested action of an `evaluate --json` file
(e.g. NN-only's zero-shot test) against the ground truth (`articulate act --ground-truth`).

    python3 scripts/door_test_errors.py BIN runs/mixed/door-1000/eval-900000/m0-nn-only.json [...]

Per file: the right hinge side (pitch within π/2 of the true one, mod 2π), the radius error
median (q25–q75), and how many tests are on the right side with the radius within 1 cm.
"""
import json
import math
import subprocess
import sys

from quantiles import quantile


def truth(binary, seed):
    out = subprocess.run([binary, "act", "--domain", "door", "--seed", str(seed), "--ground-truth", "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)["results"][0]["action"]


def main() -> None:
    binary, files = sys.argv[1], sys.argv[2:]
    print("| file | right hinge side | radius error median (q25–q75) | right side, radius within 1 cm | successes |")
    print("|---|---|---|---|---|")
    for f in files:
        per = json.load(open(f))["per_mechanism"]
        side, err, both = 0, [], 0
        for m in per:
            pitch, radius, _ = m["final_action"]
            t_pitch, t_radius, _ = truth(binary, m["seed"])
            d = (pitch - t_pitch) % (2 * math.pi)
            right = min(d, 2 * math.pi - d) < math.pi / 2
            e = abs(radius - t_radius)
            side += right
            err.append(e)
            both += right and e <= 0.01
        succ = sum(m["success"] for m in per)
        print(f"| {f} | {side}/{len(per)} | {100 * quantile(err, 0.5):.1f} cm ({100 * quantile(err, 0.25):.1f}–{100 * quantile(err, 0.75):.1f}) "
              f"| {both}/{len(per)} | {succ}/{len(per)} |")


if __name__ == "__main__":
    main()
