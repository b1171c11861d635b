"""``BusyboxEnv``: one episode is one novel mechanism (Gymnasium's API)."""

import json
import os
import tempfile

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _articulate

SUCCESS_REGRET = _articulate.SUCCESS_REGRET
_RENDERERS = {}


def _renderer(config=None):
    """One offscreen renderer per process and config (a bevy app: costly to start, cheap to reuse)."""
    if config not in _RENDERERS:
        _private_runtime_dir()
        _RENDERERS[config] = _articulate.Renderer(config)
    return _RENDERERS[config]


def config_text(config):
    """``config=`` as the CLI's ``--config`` takes it: None (the reference defaults), a path to a
    TOML file, or TOML text."""
    if config is None:
        return None
    if isinstance(config, os.PathLike) or (isinstance(config, str) and "\n" not in config and os.path.isfile(config)):
        with open(config) as f:
            return f.read()
    if isinstance(config, str):
        return config
    raise TypeError(f"config must be a path or TOML text, not {type(config).__name__}")


def _private_runtime_dir():
    """winit and wgpu complain on every render when XDG_RUNTIME_DIR is unset (as the CLI does)."""
    if not os.environ.get("XDG_RUNTIME_DIR"):
        path = os.path.join(tempfile.gettempdir(), "articulate-xdg")
        os.makedirs(path, mode=0o700, exist_ok=True)
        os.environ["XDG_RUNTIME_DIR"] = path


class BusyboxEnv(gym.Env):
    """A busybox holding one slider or door. Observation: ``{"image": uint8 H × W × 3 context
    image (the network's input), "policy": 0 prismatic / 1 revolute}``; action: the domain's
    parameters (prismatic: pitch, q; revolute: pitch, radius, q) in a ``Box``; reward: the
    handle's net motion (m); terminated when the regret is below the config's
    ``protocol.success_regret`` (0.05); truncated after `max_steps` interactions.
    ``reset(seed=S)`` draws mechanism S exactly as the CLI does; without a seed, a novel mechanism
    from seed 1,000,000 + a draw of the env's generator. ``config``: what ``--config`` takes (a
    TOML path or text), e.g. ``[render] style = "realistic"`` for the realistic images.
    ``normalize_actions=True``: the action space is [-1, 1] per parameter, mapped affinely onto
    the action bounds (``action_bounds``) before execution, as Gymnasium's ``check_env`` and
    most RL libraries expect; ``info["action"]`` holds the executed parameters."""

    # One frame per interaction: the scene is at rest before each.
    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(self, domain="slider", seed=None, max_steps=100, ground_truth_info=False, render_mode="rgb_array",
                 config=None, normalize_actions=False):
        if domain not in ("slider", "door"):
            raise _articulate.ConfigError(f"`{domain}` is not slider or door")
        self.domain, self.max_steps, self.ground_truth_info = domain, int(max_steps), ground_truth_info
        self.render_mode = render_mode
        self.config = config_text(config)
        self.success_regret = _articulate.success_regret(self.config)
        probe = _articulate.Busybox(domain, 0, self.config)
        low, high = (np.asarray(b, dtype=np.float64) for b in probe.action_bounds())
        self.action_bounds, self.normalize_actions = (low, high), bool(normalize_actions)
        if self.normalize_actions:
            self.action_space = spaces.Box(low=-1.0, high=1.0, shape=low.shape, dtype=np.float64)
        else:
            self.action_space = spaces.Box(low=low, high=high, dtype=np.float64)
        h, w = _articulate.context_shape(self.config)
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, shape=(h, w, 3), dtype=np.uint8),
            "policy": spaces.Discrete(2),
        })
        self._first_seed, self.busybox, self._image, self._steps = seed, None, None, 0
        self._ahead = []  # (seed, busybox, image) of the next seedless resets, rendered in one batch

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._ahead = []  # a new generator: the seeds drawn ahead are no longer its next ones
        if seed is None and self._first_seed is not None:
            seed, self._first_seed = self._first_seed, None
        if seed is None:
            if not self._ahead:
                self._draw_ahead()
            _, self.busybox, self._image = self._ahead.pop(0)
        else:
            self.busybox = _articulate.Busybox(self.domain, int(seed), self.config)
            self._image = _renderer(self.config).context_image(self.busybox)
        self._steps = 0
        return self._obs(), self._info_at_reset()

    def step(self, action):
        if self.busybox is None:
            raise _articulate.Error("call reset() before step()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise _articulate.InputError(f"a {self.domain} action has shape {self.action_space.shape}, not {action.shape}")
        if self.normalize_actions:
            if not np.all(np.isfinite(action)) or np.any(np.abs(action) > 1.0):
                raise _articulate.InputError(f"a normalised action lies in [-1, 1], not {action.tolist()}")
            low, high = self.action_bounds
            action = low + (action + 1.0) * 0.5 * (high - low)
        result = self.busybox.execute([float(a) for a in action])
        self._steps += 1
        terminated = bool(result["regret"] < self.success_regret)
        truncated = bool(not terminated and self._steps >= self.max_steps)
        info = {"regret": result["regret"], "motion": result["net_motion"], "end": result["end"],
                "final_joint_position": result["final_joint_position"], "action": action}
        if self.ground_truth_info:
            info["ground_truth"] = np.asarray(self.busybox.ground_truth())
        # The scene is at rest again before every interaction: the same image, as a copy
        # (Gymnasium's users keep what they are handed).
        return self._obs(copy=True), float(result["net_motion"]), terminated, truncated, info

    #: Seedless resets draw this many mechanisms ahead from the env's generator and render them
    #: in one pipelined batch; the seeds, and so the episodes, are those drawn one at a time.
    AHEAD = 16

    def _draw_ahead(self):
        start = _articulate.TEST_SEED_START
        seeds = [start + int(self.np_random.integers(0, 1_000_000)) for _ in range(self.AHEAD)]
        boxes = [_articulate.Busybox(self.domain, s, self.config) for s in seeds]
        self._ahead = list(zip(seeds, boxes, _renderer(self.config).context_images(boxes)))

    def render(self):
        return None if self._image is None else self._image.copy()

    def export_urdf(self, path):
        """Writes the current busybox as URDF (PyBullet, MuJoCo; a link named ``handle``)."""
        if self.busybox is None:
            raise _articulate.Error("call reset() before export_urdf()")
        with open(path, "w") as f:
            f.write(self.busybox.urdf())

    def _obs(self, copy=False):
        image = self._image.copy() if copy else self._image
        return {"image": image, "policy": int(self.busybox.policy)}

    def _info_at_reset(self):
        info = {"seed": int(self.busybox.seed), "max_net_motion": self.busybox.max_net_motion,
                "mechanism": json.loads(self.busybox.params_json)}
        if self.ground_truth_info:
            info["ground_truth"] = np.asarray(self.busybox.ground_truth())
        return info
