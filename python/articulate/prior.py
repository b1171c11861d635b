"""The prior network and the agents, over the native classes."""

import numpy as np

from . import _articulate


class Prior:
    """A prior file (a checkpoint or an ensemble), as ``--prior`` reads it."""

    def __init__(self, native, path):
        self._native, self.path = native, str(path)

    @classmethod
    def load(cls, path):
        return cls(_articulate.Prior(str(path)), path)

    @property
    def domain(self):
        return self._native.domain

    @property
    def summary(self):
        return self._native.summary

    def predict(self, image, actions):
        """Predicted net motion (m) of each row of `actions` (N × d) on the mechanism whose
        context image (uint8 H × W × 3, as ``BusyboxEnv`` observes it) is `image`."""
        image = np.ascontiguousarray(image, dtype=np.uint8)
        actions = np.ascontiguousarray(np.atleast_2d(actions), dtype=np.float64)
        return self._native.predict(image, actions)


class Agent:
    """An agent on one busybox: ``propose()``, ``observe(action, reward)``, ``best_estimate()``.

    `kind`: random, gp-ucb, gp-ucb-fitted, cpp, cpp-fitted, nn-only, cpp-t, pibo, pibo-fixed or
    pretrained-gp (its prior file from `articulate pretrain-kernel`);
    the prior agents (cpp*, nn-only, pibo*) need `prior`. `busybox`: an ``articulate.Busybox`` or a ``BusyboxEnv`` after ``reset``."""

    def __init__(self, kind, busybox=None, prior=None, beta=2.0):
        self.kind, self.prior, self.beta = kind, prior, beta
        self._native = None
        if busybox is not None:
            self.reset(busybox)

    def reset(self, busybox):
        """Starts over on `busybox` (a new mechanism: a new session)."""
        env = getattr(busybox, "unwrapped", busybox)
        image = getattr(env, "_image", None)  # an env after reset has rendered it already
        busybox = getattr(env, "busybox", busybox)
        if busybox is None:
            raise _articulate.Error("the env has no busybox yet: call env.reset() first")
        if self.prior is not None and image is None:
            from .env import _renderer

            image = _renderer().context_image(busybox)
        native_prior = None if self.prior is None else self.prior._native
        self._native = _articulate.Agent(self.kind, busybox, image, native_prior, self.beta)
        return self

    def propose(self):
        return np.asarray(self._session().propose())

    def observe(self, action, reward):
        self._session().observe([float(a) for a in np.ravel(action)], float(reward))

    def best_estimate(self):
        return np.asarray(self._session().best_estimate())

    def _session(self):
        if self._native is None:
            raise _articulate.Error("the agent has no busybox yet: Agent(kind, busybox) or agent.reset(busybox)")
        return self._native
