#!/usr/bin/env python3
"""Where NN-only's zero-shot tests miss: each tested action against the mechanism's ground truth
(standard library only).

    python3 scripts/nn_only_misses.py runs/.../m0-nn-only.json [more.json ...] [--bin path/to/articulate]

Per file (an `evaluate --agent nn-only --json`), for the successes and the misses:
* doors: the signed radius error (cm), how many have hinge side and angle right (pitch within
  0.2 rad, angle within 0.1 rad of the truth's), i.e. miss on the radius alone, and the door widths;
* sliders: the angle between the commanded motion (q·(cos p, −sin p), so the pitch seam does not
  count) and the track's axis, the pushed distance |q| against the truth's, and the track lengths.
"""
import json
import math
import sys

from ground_truth import binary, ground_truth
from quantiles import quantile


def door_row(a: list, gt: list, params: dict) -> dict:
    pitch = abs((a[0] - gt[0] + math.pi) % (2 * math.pi) - math.pi)
    return {"radius error (cm)": 100 * (a[1] - gt[1]), "side and angle right": pitch < 0.2 and abs(a[2] - gt[2]) < 0.1,
            "door width (cm)": 100 * params["width"]}


def slider_row(a: list, gt: list, params: dict) -> dict:
    u = (a[1] * math.cos(a[0]), -a[1] * math.sin(a[0]))
    v = (gt[1] * math.cos(gt[0]), -gt[1] * math.sin(gt[0]))
    cos = (u[0] * v[0] + u[1] * v[1]) / max(math.hypot(*u) * math.hypot(*v), 1e-12)
    angle = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
    # Either way along the track can open a slider (the ground truth is one of the two), so the
    # error is the angle to the track's axis.
    return {"axis error (deg)": min(angle, 180 - angle), "|q| / truth's": abs(a[1]) / abs(gt[1]),
            "track length (cm)": 100 * params["range"]}


def main() -> None:
    args = sys.argv[1:]
    exe = binary(args)
    for path in args:
        doc = json.load(open(path))
        domain = doc["config"]["evaluate"]["domain"]
        rows = []
        for p in doc["per_mechanism"]:
            truth = ground_truth(exe, domain, p["seed"])
            gt, params = truth["results"][0]["action"], truth["mechanism"]["params"]
            row = (door_row if domain == "door" else slider_row)(p["final_action"], gt, params)
            rows.append((p["success"], row))
        print(f"{path} ({domain})")
        for name, ok in [("successes", True), ("misses", False)]:
            sel = [r for s, r in rows if s == ok]
            if not sel:
                print(f"  {name}: none")
                continue
            parts = []
            for key in sel[0]:
                vals = [r[key] for r in sel]
                if isinstance(vals[0], bool):
                    parts.append(f"{key} {sum(vals)}")
                else:
                    parts.append(f"{key} {min(vals):+.1f} to {max(vals):+.1f}, median {quantile(vals, 0.5):+.1f}")
            print(f"  {name}: {len(sel)}; " + "; ".join(parts))


if __name__ == "__main__":
    main()
