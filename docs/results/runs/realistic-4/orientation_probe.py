"""Diagnostic (#34): can an encoder read a randomised slider's track orientation from its image?

Trains small encoders, apart from the prior, to regress the track's image-plane orientation
(cos 2φ, sin 2φ: sign-free) from `articulate render --count` images and their keypoints.csv, and
reports the held-out median angle error. Run from the repository root:

  articulate --config experiments/recipes/randomised.toml render --domain slider --seed 0 --count 2000 --out /tmp/probe/train
  articulate --config experiments/recipes/randomised.toml render --domain slider --seed 900000 --count 300 --out /tmp/probe/val
  .venv/bin/python docs/results/runs/realistic-4/orientation_probe.py /tmp/probe 250 > docs/results/runs/realistic-4/orientation-probe-250.json
  .venv/bin/python docs/results/runs/realistic-4/orientation_probe.py /tmp/probe 2000 paper,presence,pool 30000 > docs/results/runs/realistic-4/orientation-probe-2000.json
"""
import csv, json, math, sys, time
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image

torch.manual_seed(0)
torch.set_num_threads(2)
MEAN, STD = np.array([0.485, 0.456, 0.406]), np.array([0.229, 0.224, 0.225])


def load(folder, limit=None):
    rows = list(csv.DictReader(open(f"{folder}/keypoints.csv")))[:limit]
    imgs, targets = [], []
    for r in rows:
        img = (np.asarray(Image.open(f"{folder}/{r['file']}").convert("RGB"), dtype=np.float64) / 255 - MEAN) / STD
        imgs.append(img.transpose(2, 0, 1)[:, 1:, 1:])  # the network's crop drops row and column 0
        dx = float(r["axis_b_col"]) - float(r["axis_a_col"])
        dy = float(r["axis_b_row"]) - float(r["axis_a_row"])
        phi = math.atan2(dy, dx)
        targets.append([math.cos(2 * phi), math.sin(2 * phi)])
    x = F.avg_pool2d(torch.tensor(np.array(imgs), dtype=torch.float32), 2, ceil_mode=True)  # image_pool = 2
    return x, torch.tensor(targets, dtype=torch.float32)


class SpatialSoftmax(nn.Module):
    def __init__(self):
        super().__init__()
        self.temperature = nn.Parameter(torch.ones(1))

    def forward(self, f):
        n, c, h, w = f.shape
        p = F.softmax(f.flatten(2) / self.temperature, -1).view(n, c, h, w)
        ys, xs = torch.linspace(-1, 1, h), torch.linspace(-1, 1, w)
        return torch.cat([(p.sum(2) * xs).sum(-1), (p.sum(3) * ys).sum(-1)], 1)


class Encoder(nn.Module):
    """`readout`: 'keypoints' (the paper's spatial softmax), 'keypoints+presence' (and each
    channel's max), 'pool' (global average and max pooling, no keypoints). `blocks`: residual
    3 × 3 blocks between the two 7 × 7 convolutions (GroupNorm, as network.residual_blocks)."""

    def __init__(self, readout, width=16, blocks=0):
        super().__init__()
        self.readout = readout
        self.conv1 = nn.Conv2d(3, width, 7, padding=3, padding_mode="replicate")
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.GroupNorm(width // 4, width), nn.ReLU(), nn.Conv2d(width, width, 3, padding=1, padding_mode="replicate"),
                          nn.GroupNorm(width // 4, width), nn.ReLU(), nn.Conv2d(width, width, 3, padding=1, padding_mode="replicate"))
            for _ in range(blocks))
        self.conv2 = nn.Conv2d(width, 16, 7, padding=3, padding_mode="replicate")
        self.softmax = SpatialSoftmax()
        inputs = {"keypoints": 32, "keypoints+presence": 48, "pool": 32}[readout]
        self.head = nn.Sequential(nn.Linear(inputs, 64), nn.ReLU(), nn.Linear(64, 2))

    def forward(self, x):
        f = self.conv1(x)
        for b in self.blocks:
            f = f + b(f)
        f = self.conv2(F.relu(f))
        if self.readout == "pool":
            z = torch.cat([f.mean((2, 3)), f.amax((2, 3))], 1)
        else:
            z = self.softmax(f)
            if self.readout == "keypoints+presence":
                z = torch.cat([z, f.amax((2, 3))], 1)
        return self.head(z)


def angle_error_deg(pred, target):
    a = torch.atan2(pred[:, 1], pred[:, 0]) / 2
    b = torch.atan2(target[:, 1], target[:, 0]) / 2
    d = torch.remainder(a - b + math.pi / 2, math.pi) - math.pi / 2
    return d.abs() * 180 / math.pi


def run(name, model, train, val, epochs=30, batch=32):
    (xt, yt), (xv, yv) = train, val
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    t0 = time.time()
    for _ in range(epochs):
        order = torch.randperm(len(xt))
        model.train()
        for i in range(0, len(xt), batch):
            idx = order[i:i + batch]
            loss = F.mse_loss(model(xt[idx]), yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    model.eval()
    with torch.no_grad():
        train_err = angle_error_deg(model(xt[:300]), yt[:300]).median().item()
        val_err = angle_error_deg(model(xv), yv).median().item()
        val_mse = F.mse_loss(model(xv), yv).item()
    out = {"encoder": name, "train_images": len(xt), "epochs": epochs, "train_median_deg": round(train_err, 1),
           "validation_median_deg": round(val_err, 1), "validation_mse": round(val_mse, 4), "seconds": round(time.time() - t0)}
    print(json.dumps(out), file=sys.stderr)
    return out


ENCODERS = {
    "paper": ("paper (keypoints)", lambda: Encoder("keypoints")),
    "presence": ("paper + channel presence", lambda: Encoder("keypoints+presence")),
    "pool": ("paper convolutions, pooled (no keypoints)", lambda: Encoder("pool")),
    "residual": ("residual (2 blocks, 32 wide), keypoints", lambda: Encoder("keypoints", 32, 2)),
    "residual-presence": ("residual (2 blocks, 32 wide) + channel presence", lambda: Encoder("keypoints+presence", 32, 2)),
}

if __name__ == "__main__":
    # ROOT [SIZES [ENCODERS [SAMPLES]]]: training-set sizes, encoder keys, and the training
    # samples each run sees (epochs = SAMPLES / size).
    root = sys.argv[1]
    sizes = [int(v) for v in (sys.argv[2] if len(sys.argv) > 2 else "250,2000").split(",")]
    keys = (sys.argv[3] if len(sys.argv) > 3 else ",".join(ENCODERS)).split(",")
    samples = int(sys.argv[4]) if len(sys.argv) > 4 else 15000
    val = load(f"{root}/val")
    results = []
    for n in sizes:
        train = load(f"{root}/train", n)
        for key in keys:
            name, make = ENCODERS[key]
            results.append(run(name, make(), train, val, max(1, samples // n)))
    print(json.dumps({"guess_median_deg": 45.0, "results": results}, indent=1))
