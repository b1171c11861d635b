"""Timings of the Python API (README numbers): env.step against the native execute, reset, Prior.predict on 1,000 actions.

    .venv/bin/python python/bench.py      # from the repository root, after make python
"""
import json
import time

import numpy as np

import articulate
env = articulate.BusyboxEnv("door"); env.reset(seed=1_000_003)
rng = np.random.default_rng(0)
acts = rng.uniform(env.action_space.low, env.action_space.high, size=(200, 3))
t = time.perf_counter()
for a in acts: env.step(a)
step = (time.perf_counter() - t) / len(acts)
bb = articulate.Busybox("door", 1_000_003)
t = time.perf_counter()
for a in acts: bb.execute(list(a))
native = (time.perf_counter() - t) / len(acts)
t = time.perf_counter()
for s in range(50): env.reset(seed=1_000_000 + s)
reset = (time.perf_counter() - t) / 50
fresh = articulate.BusyboxEnv("door"); fresh.reset(seed=0)
t = time.perf_counter()
for s in range(64): fresh.reset()
reset_seedless = (time.perf_counter() - t) / 64
prior = articulate.Prior.load("assets/priors/door.safetensors")
obs, _ = env.reset(seed=1_000_003)
big = rng.uniform(env.action_space.low, env.action_space.high, size=(1000, 3))
prior.predict(obs["image"], big)
t = time.perf_counter()
for _ in range(20): prior.predict(obs["image"], big)
pred = (time.perf_counter() - t) / 20
print(json.dumps({"env_step_ms": step * 1e3, "busybox_execute_ms": native * 1e3, "reset_ms": reset * 1e3, "reset_seedless_pipelined_ms": reset_seedless * 1e3, "predict_1000_ms": pred * 1e3}))
