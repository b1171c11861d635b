"""articulate from Python: the busybox environment (Gymnasium), the agents and the prior of
the Rust library — the same simulator, renderer, GP-UCB and network, no second implementation.

    import articulate, gymnasium
    env = gymnasium.make("articulate/Busybox-v0", domain="door")
    obs, info = env.reset(seed=1_000_003)          # the CLI's mechanism 1,000,003
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Errors of the library raise ``articulate.Error`` (a ``ValueError``) with articulate's message;
its subclasses say which kind: ``ConfigError`` (a bad config, domain or agent name),
``PriorError`` (a missing, corrupt or mismatched prior file) and ``InputError`` (an action,
reward, image or count of the wrong shape or value).
"""

import json as _json

from . import _articulate
from ._articulate import (Busybox, ConfigError, Error, InputError, PriorError, Renderer, GIT_HASH, SUCCESS_REGRET,
                          TEST_SEED_START, __version__)
from .env import BusyboxEnv, config_text
from .prior import Agent, Prior

__all__ = ["Agent", "Busybox", "BusyboxEnv", "ConfigError", "Error", "GIT_HASH", "InputError", "Prior", "PriorError", "Renderer",
           "SUCCESS_REGRET", "TEST_SEED_START", "evaluate", "__version__"]


def evaluate(domain, agent, seed_start=_articulate.TEST_SEED_START, count=20, prior=None, t=None, config=None):
    """Evaluates `agent` on `count` novel mechanisms from `seed_start`: exactly the object of
    ``articulate evaluate --json`` (config, per mechanism, summary). `prior`: a path (the
    prior agents; default ``assets/priors/DOMAIN.safetensors``); `config`: what ``--config``
    takes (a TOML path or text)."""
    path = getattr(prior, "path", prior)
    return _json.loads(_articulate.evaluate_json(domain, agent, seed_start, count, path, t, config_text(config)))


def _register():
    try:
        import gymnasium
    except ImportError:  # the package works without Gymnasium's registry
        return
    if "articulate/Busybox-v0" not in gymnasium.registry:
        gymnasium.register(id="articulate/Busybox-v0", entry_point="articulate.env:BusyboxEnv")


_register()
