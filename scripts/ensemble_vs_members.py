#!/usr/bin/env python3
"""Why an ensemble's zero-shot test can score below its best members (doors; standard library only).

    python3 scripts/ensemble_vs_members.py runs/mixed/door-100/optimum0.1/eval-900000 [--bin path/to/articulate]

Reads the folder's NN-only files m0..m4-nn-only.json and ens-nn-only.json (the same doors) and each
door's ground truth (`articulate act --ground-truth`). Per prior: successes, tested hinge side right
(pitch within 0.5 rad of the truth's), the tested radius's signed error against the true handle radius
(median and quartiles) and how many land within 1 cm. Then how the members agree: the per-door spread
of their radii, and the ensemble's success against the number of members that open the same door.
"""
import json
import math
import pathlib
import sys

from ground_truth import binary, ground_truth
from quantiles import quantile


def row(name: str, per: list, gt: list) -> str:
    err = [100 * (p["final_action"][1] - g[1]) for p, g in zip(per, gt)]
    side = sum(abs((p["final_action"][0] - g[0] + math.pi) % (2 * math.pi) - math.pi) < 0.5 for p, g in zip(per, gt))
    return (f"| {name} | {sum(p['success'] for p in per)} | {side} | {quantile(err, 0.5):+.1f} "
            f"({quantile(err, 0.25):+.1f} to {quantile(err, 0.75):+.1f}) | {sum(abs(e) < 1 for e in err)} |")


def main() -> None:
    args = sys.argv[1:]
    exe = binary(args)
    folder = pathlib.Path(args[0])
    members = [json.loads(f.read_text())["per_mechanism"] for f in sorted(folder.glob("m[0-9]*-nn-only.json"))]
    ens = json.loads((folder / "ens-nn-only.json").read_text())["per_mechanism"]
    assert all([p["seed"] for p in m] == [p["seed"] for p in ens] for m in members), "files differ in doors"
    gt = [ground_truth(exe, "door", p["seed"])["results"][0]["action"] for p in ens]
    print(f"{folder}: {len(ens)} doors, {len(members)} members")
    print("| prior | NN-only successes | side right | radius error, cm: median (q25 to q75) | within 1 cm |")
    print("|---|---|---|---|---|")
    for k, m in enumerate(members):
        print(row(f"member {k}", m, gt))
    print(row("ensemble (mean)", ens, gt))
    spread = [math.sqrt(sum((m[i]["final_action"][1] - sum(n[i]["final_action"][1] for n in members) / len(members)) ** 2
                            for m in members) / len(members)) for i in range(len(ens))]
    print(f"members' radius sd per door: median {100 * quantile(spread, 0.5):.1f} cm")
    opened = [sum(m[i]["success"] for m in members) for i in range(len(ens))]
    print("| members opening the door | doors | ensemble opens |")
    print("|---|---|---|")
    for n in range(len(members) + 1):
        doors = [i for i in range(len(ens)) if opened[i] == n]
        print(f"| {n} | {len(doors)} | {sum(ens[i]['success'] for i in doors)} |")


if __name__ == "__main__":
    main()
