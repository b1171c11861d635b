#!/usr/bin/env python3
"""Golden fixtures for the fitted kernel (`articulate::gp::hyper`, the `gp-ucb-fitted` agent)
from BoTorch's `SingleTaskGP`, written to tests/fixtures/gp-fit/ for `tests/spec.rs`.

    .venv/bin/python -m pip install botorch==0.18.1 gpytorch==1.15.2   # once, beside .venv's torch
    .venv/bin/python scripts/gp_fit_fixtures.py

Each fixture is one data set in the action space (reward-like targets), with
- `at_theta`: a fixed (length scales, noise) with the constant mean at its profiled optimum,
  and GPyTorch's loss there: −(ExactMarginalLogLikelihood incl. the priors' log densities)
  — an exact check of the objective;
- `fitted`: `fit_gpytorch_mll`'s hyperparameters and loss, and the posterior (latent mean and
  variance, raw units) at held-out points under them.
The versions used are recorded in every file; the defaults followed are SingleTaskGP's:
Normalize(bounds), Standardize, RBF ARD with LogNormal(√2 + ½ ln d, √3) on the length scales
(≥ 0.025), Gaussian noise with LogNormal(−4, 1) (≥ 1e-4), ConstantMean.
"""

import json
import math
import pathlib

import botorch
import gpytorch
import numpy as np
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms import Normalize, Standardize
from gpytorch.mlls import ExactMarginalLogLikelihood

torch.set_default_dtype(torch.float64)
OUT = pathlib.Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "gp-fit"
PI = math.pi
BOUNDS = {
    "slider": [[-PI, 0.0], [-0.25, 0.25]],
    "door": [[0.0, 2 * PI], [0.055, 0.15], [-PI / 2, 0.0]],
}


def reward(domain, x, rng):
    """Reward-like targets: a smooth bump of motion (m) around a hidden best action, plus noise."""
    if domain == "slider":
        best = np.array([-1.2, 0.2])
        scale = np.array([0.5, 0.15])
    else:
        best = np.array([2.0, 0.1, -1.2])
        scale = np.array([0.6, 0.03, 0.4])
    z = ((x - best) / scale) ** 2
    return 0.12 * np.exp(-0.5 * z.sum(axis=1)) + 0.002 * rng.standard_normal(len(x))


def model_for(x, y, bounds):
    d = x.shape[1]
    return SingleTaskGP(
        torch.tensor(x),
        torch.tensor(y)[:, None],
        input_transform=Normalize(d=d, bounds=torch.tensor(bounds).T),
        outcome_transform=Standardize(m=1),
    )


def loss(model):
    """−mll as fit_gpytorch_mll minimises it (the priors' terms included, divided by n)."""
    model.train()
    mll = ExactMarginalLogLikelihood(model.likelihood, model)
    out = model(*model.train_inputs)  # transformed in forward, as BoTorch's loss closure does
    x = model.transform_inputs(X=model.train_inputs[0])
    return -mll(out, model.train_targets, x).item()


def profiled_constant(model):
    """The constant mean that maximises the likelihood given the kernel and noise."""
    model.train()
    x = model.transform_inputs(X=model.train_inputs[0])
    with torch.no_grad():
        k = model.covar_module(x).to_dense() + model.likelihood.noise * torch.eye(len(x))
        one = torch.ones(len(x))
        ki1 = torch.linalg.solve(k, one)
        return (ki1 @ model.train_targets / ki1.sum()).item()


def hyper(model):
    return {
        "length_scales_unit": model.covar_module.lengthscale.detach().flatten().tolist(),
        "noise_standardised": model.likelihood.noise.item(),
        "constant_standardised": model.mean_module.constant.item(),
    }


def fixture(domain, n, seed):
    rng = np.random.default_rng(seed)
    bounds = np.array(BOUNDS[domain])
    d = len(bounds)
    x = bounds[:, 0] + (bounds[:, 1] - bounds[:, 0]) * rng.random((n + 10, d))
    y = reward(domain, x, rng)
    (xt, yt), (xq, _) = (x[:n], y[:n]), (x[n:], y[n:])
    model = model_for(xt, yt, BOUNDS[domain])
    # The objective at a fixed point, the constant at its profiled optimum.
    theta_l = [0.3, 0.5, 0.2][:d]
    theta_noise = 0.05
    model.covar_module.lengthscale = torch.tensor(theta_l)
    model.likelihood.noise = torch.tensor([theta_noise])
    model.mean_module.constant.data.fill_(profiled_constant(model))
    at_theta = {**hyper(model), "loss": loss(model)}
    # The fit from BoTorch's own initialisation.
    model = model_for(xt, yt, BOUNDS[domain])
    fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
    fitted = {**hyper(model), "loss": loss(model)}
    model.eval()
    with torch.no_grad():
        post = model.posterior(torch.tensor(xq))
    return {
        "versions": {"botorch": botorch.__version__, "gpytorch": gpytorch.__version__, "torch": torch.__version__},
        "domain": domain,
        "bounds": BOUNDS[domain],
        "train_x": xt.tolist(),
        "train_y": yt.tolist(),
        "standardisation": {"offset": float(yt.mean()), "scale": float(yt.std(ddof=1))},
        "at_theta": at_theta,
        "fitted": fitted,
        "query_x": xq.tolist(),
        "posterior_mean": post.mean.flatten().tolist(),
        "posterior_variance": post.variance.flatten().tolist(),
    }


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    cases = [("slider", 8, 1), ("slider", 30, 2), ("slider", 80, 3), ("door", 10, 4), ("door", 40, 5), ("door", 100, 6)]
    for i, (domain, n, seed) in enumerate(cases):
        path = OUT / f"{i:02d}-{domain}-n{n}.json"
        path.write_text(json.dumps(fixture(domain, n, seed), indent=1) + "\n")
        print(path)


if __name__ == "__main__":
    main()
