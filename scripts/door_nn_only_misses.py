#!/usr/bin/env python3
"""Where door NN-only tests miss: each tested action against the door's ground truth (standard library only).

    python3 scripts/door_nn_only_misses.py runs/.../m0-nn-only.json [more.json ...] [--bin path/to/articulate]

Per file (an `evaluate --agent nn-only --json` of doors): for the successes and the misses, the
signed radius error (cm) range and median; how many misses have the hinge side and angle right
(pitch within 0.2 rad, angle within 0.1 rad of the truth's), i.e. miss on the radius alone; and
the misses' door widths against all doors'.
"""
import json
import math
import subprocess
import sys

from quantiles import quantile


def truth(exe: str, seed: int) -> tuple:
    out = subprocess.run([exe, "act", "--domain", "door", "--seed", str(seed), "--ground-truth", "--json"],
                         capture_output=True, text=True, check=True).stdout
    j = json.loads(out)
    return j["results"][0]["action"], j["mechanism"]["params"]


def main() -> None:
    args = sys.argv[1:]
    exe = "target/debug/articulate"
    if "--bin" in args:
        i = args.index("--bin")
        exe = args[i + 1]
        del args[i:i + 2]
    for path in args:
        rows = []
        for p in json.load(open(path))["per_mechanism"]:
            gt, params = truth(exe, p["seed"])
            a = p["final_action"]
            pitch = abs((a[0] - gt[0] + math.pi) % (2 * math.pi) - math.pi)
            rows.append((p["success"], 100 * (a[1] - gt[1]), pitch < 0.2 and abs(a[2] - gt[2]) < 0.1, 100 * params["width"]))
        print(path)
        for name, ok in [("successes", True), ("misses", False)]:
            sel = [r for r in rows if r[0] == ok]
            if not sel:
                print(f"  {name}: none")
                continue
            err = [r[1] for r in sel]
            print(f"  {name}: {len(sel)}; radius error {min(err):+.1f} to {max(err):+.1f} cm, median {quantile(err, 0.5):+.1f}; "
                  f"pitch and angle right {sum(r[2] for r in sel)}; door width median {quantile([r[3] for r in sel], 0.5):.1f} cm")
        print(f"  all doors: width median {quantile([r[3] for r in rows], 0.5):.1f} cm")


if __name__ == "__main__":
    main()
