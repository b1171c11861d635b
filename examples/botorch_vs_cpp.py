#!/usr/bin/env python3
"""BoTorch's own GP-UCB against articulate's GP-UCB and CPP on the same novel mechanisms, with
the same count: interactions to success = exploration actions before the best-estimate test
(the argmax of the posterior mean, tested but never learned from) first reaches regret < 0.05;
a test before any exploration, so 0 is possible; capped.

    .venv/bin/python -m pip install botorch==0.18.1 gpytorch==1.15.2   # once, beside the .venv torch
    .venv/bin/python examples/botorch_vs_cpp.py --domain slider --count 50

Prints interactions to success (median, q25–q75, successes) and the time per decision (the
agent's choice only: BoTorch and articulate's gp-ucb-fitted fit their GP's hyperparameters
and optimise the acquisition; articulate's gp-ucb keeps the reference's fixed kernel). articulate's two rows are driven through the
same loop here and checked against `articulate.evaluate` (the CLI's count) mechanism for
mechanism.
"""

import argparse
import json
import pathlib
import time

import numpy as np
import torch
from botorch.acquisition import PosteriorMean, UpperConfidenceBound
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms import Normalize, Standardize
from botorch.optim import optimize_acqf
from gpytorch.mlls import ExactMarginalLogLikelihood

import articulate

ROOT = pathlib.Path(__file__).resolve().parents[1]
SUCCESS = 0.05


class BoTorchUcb:
    """GP-UCB as BoTorch's documentation builds it: SingleTaskGP (0.18: squared exponential,
    ARD, the dimension-scaled LogNormal priors of Hvarfner et al. 2024, fitted by marginal
    likelihood every step) on normalised inputs and standardised rewards, UCB with the same β as
    articulate's, the best estimate the argmax of the posterior mean."""

    def __init__(self, low, high, beta, seed):
        self.bounds = torch.tensor(np.stack([low, high]), dtype=torch.double)
        self.beta, self.X, self.Y = beta, [], []
        self.rng = np.random.default_rng(seed)

    def _model(self):
        X, Y = torch.tensor(np.array(self.X)), torch.tensor(np.array(self.Y))[:, None]
        gp = SingleTaskGP(X, Y, input_transform=Normalize(d=X.shape[1], bounds=self.bounds), outcome_transform=Standardize(m=1))
        fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
        return gp

    def _argmax(self, acquisition):
        x, _ = optimize_acqf(acquisition, bounds=self.bounds, q=1, num_restarts=4, raw_samples=256)
        return x[0].numpy()

    def propose(self):
        if len(self.X) < 1:  # nothing to fit yet: one uniform draw
            return self.rng.uniform(self.bounds[0].numpy(), self.bounds[1].numpy())
        return self._argmax(UpperConfidenceBound(self._model(), beta=self.beta))

    def observe(self, action, reward):
        self.X.append(np.asarray(action, dtype=float))
        self.Y.append(float(reward))

    def best_estimate(self):
        if not self.X:
            return self.rng.uniform(self.bounds[0].numpy(), self.bounds[1].numpy())
        return self._argmax(PosteriorMean(self._model()))


def session(env, agent, cap):
    """(interactions to success or the cap, success, seconds per decision)."""
    decisions, spent = 0, 0.0

    def timed(f):
        nonlocal decisions, spent
        t = time.perf_counter()
        out = f()
        spent, decisions = spent + time.perf_counter() - t, decisions + 1
        return np.clip(out, env.action_space.low, env.action_space.high)

    for k in range(cap + 1):
        test = env.unwrapped.busybox.execute([float(v) for v in timed(agent.best_estimate)])
        if test["regret"] < SUCCESS:
            return k, True, spent / decisions
        if k == cap:
            break
        a = timed(agent.propose)
        _, reward, _, _, _ = env.step(a)
        agent.observe(a, reward)
    return cap, False, spent / decisions


def summary(name, rows):
    n = np.array([r[0] for r in rows])
    q25, med, q75 = np.quantile(n, [0.25, 0.5, 0.75])
    ok = sum(r[1] for r in rows)
    ms = 1e3 * np.mean([r[2] for r in rows])
    return f"| {name} | {med:g} ({q25:g}–{q75:g}) | {ok}/{len(rows)} | {ms:.1f} |"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--domain", default="slider", choices=["slider", "door"])
    p.add_argument("--seed-start", type=int, default=1_000_000)
    p.add_argument("--count", type=int, default=20)
    p.add_argument("--cap", type=int, default=100)
    p.add_argument("--json", help="also write the per-mechanism results here")
    a = p.parse_args()
    torch.manual_seed(0)
    env = articulate.BusyboxEnv(a.domain, max_steps=a.cap + 1)
    prior = articulate.Prior.load(ROOT / "assets" / "priors" / f"{a.domain}.safetensors")
    seeds = range(a.seed_start, a.seed_start + a.count)
    results = {"botorch-gp-ucb": [], "articulate-gp-ucb-fitted": [], "articulate-gp-ucb": [], "articulate-cpp": []}
    for seed in seeds:
        for name in results:
            env.reset(seed=seed)
            if name == "botorch-gp-ucb":
                agent = BoTorchUcb(env.action_space.low, env.action_space.high, beta=2.0, seed=seed)
            else:
                kind = name.split("-", 1)[1]
                agent = articulate.Agent(kind, env, prior=prior if kind == "cpp" else None)
            results[name].append(session(env, agent, a.cap))
        print(f"{a.domain} {seed}: " + ", ".join(f"{k} {v[-1][0]}" for k, v in results.items()), flush=True)
    for kind in ("gp-ucb", "gp-ucb-fitted", "cpp"):
        cli = articulate.evaluate(a.domain, kind, seed_start=a.seed_start, count=a.count,
                                  prior=str(ROOT / "assets" / "priors" / f"{a.domain}.safetensors") if kind == "cpp" else None)
        if a.cap == 100:
            same = [o["interactions"] for o in cli["per_mechanism"]] == [r[0] for r in results[f"articulate-{kind}"]]
            print(f"articulate {kind} through this loop equals articulate.evaluate (the CLI): {same}")
    print(f"\n{a.count} novel {a.domain}s (seeds {a.seed_start:,}+), cap {a.cap}:\n")
    print("| agent | interactions to success, median (q25–q75) | successes | ms per decision |")
    print("|---|---|---|---|")
    for name, rows in results.items():
        print(summary(name, rows))
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps({"args": vars(a), "git_hash": articulate.GIT_HASH, "results": results}, indent=1))


if __name__ == "__main__":
    main()
