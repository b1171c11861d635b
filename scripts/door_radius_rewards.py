#!/usr/bin/env python3
"""Door training data: mean and q90 reward against the pulled radius relative to the door's
width (the true handle radius is the width less 2 cm). Needs torch (the repo's .venv).

    .venv/bin/python scripts/door_radius_rewards.py [--near-optimum] runs/mixed/door-100/data-gp-ucb-0 runs/mixed/door-100/data-random-0

`--near-optimum` keeps only pulls on the true hinge side (pitch within 0.3 rad of π, or of 0 for
a flipped door) with an angle beyond 1.2 rad — where the ground truth pulls, so the table is
the reward along the radius where it matters for the argmax.
"""
import math
import json
import pathlib
import struct
import sys

import torch

DTYPES = {"F32": torch.float32, "F64": torch.float64, "I64": torch.int64, "I32": torch.int32, "U8": torch.uint8}


def load(path):
    raw = path.read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8 : 8 + n])
    out = {}
    for key, v in header.items():
        if key == "__metadata__":
            continue
        s, e = v["data_offsets"]
        out[key] = torch.frombuffer(bytearray(raw[8 + n + s : 8 + n + e]), dtype=DTYPES[v["dtype"]]).reshape(v["shape"])
    return out


def main() -> None:
    edges = [-0.06, -0.04, -0.03, -0.02, -0.01, 0.0, 0.01, 0.02, 0.03, 0.05]
    print("| data | radius − width | samples | mean reward | q90 reward |")
    print("|---|---|---|---|---|")
    args = sys.argv[1:]
    near = "--near-optimum" in args
    for folder in map(pathlib.Path, [a for a in args if a != "--near-optimum"]):
        arrays = load(folder / "arrays.safetensors")
        mechanisms = json.loads((folder / "dataset.json").read_text())["mechanisms"]
        width = torch.tensor([m["params"]["params"]["width"] for m in mechanisms], dtype=torch.float64)
        rel = arrays["params"][:, 1].double() - width[arrays["mechanism"].long()]
        y = arrays["net_motion"].double()
        keep = torch.ones_like(y, dtype=torch.bool)
        if near:
            flipped = torch.tensor([m["params"]["params"]["flipped"] for m in mechanisms])[arrays["mechanism"].long()]
            hinge = torch.where(flipped, 0.0, math.pi).double()
            pitch, q = arrays["params"][:, 0].double(), arrays["params"][:, 2].double()
            keep = (torch.atan2(torch.sin(pitch - hinge), torch.cos(pitch - hinge)).abs() < 0.3) & (q < -1.2)
        for lo, hi in zip(edges[:-1], edges[1:]):
            m = (rel >= lo) & (rel < hi) & keep
            if m.any():
                print(f"| {folder.name} | [{100 * lo:+.0f}, {100 * hi:+.0f}) cm | {int(m.sum())} | {y[m].mean():.3f} | {y[m].quantile(0.9):.3f} |")


if __name__ == "__main__":
    main()
