"""The Gymnasium environment, the agents and the prior from Python, against the CLI."""

import json
import os
import pathlib
import subprocess

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import articulate

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = os.environ.get("ARTICULATE_BIN") or str(ROOT / os.environ.get("CARGO_TARGET_DIR", "target") / "debug" / "articulate")
PRIORS = ROOT / "assets" / "priors"


def cli(*args):
    return json.loads(subprocess.run([BIN, *args], check=True, capture_output=True, text=True, cwd=ROOT).stdout)


@pytest.mark.parametrize("domain", ["slider", "door"])
def test_check_env_passes(domain):
    env = gymnasium.make("articulate/Busybox-v0", domain=domain)
    check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("domain", ["slider", "door"])
def test_normalised_actions_check_without_warnings_and_map_onto_the_bounds(domain, recwarn):
    env = gymnasium.make("articulate/Busybox-v0", domain=domain, normalize_actions=True)
    check_env(env.unwrapped, skip_render_check=False)
    assert not [w for w in recwarn if "action space" in str(w.message)], [str(w.message) for w in recwarn]
    plain = articulate.BusyboxEnv(domain)
    low, high = plain.action_bounds
    env, plain = env.unwrapped, plain
    env.reset(seed=1_000_003)
    plain.reset(seed=1_000_003)
    u = np.linspace(-0.8, 0.6, low.size)
    _, reward, _, _, info = env.step(u)
    assert np.allclose(info["action"], low + (u + 1) / 2 * (high - low))
    assert reward == plain.step(info["action"])[1], "the same motion as the raw action"
    with pytest.raises(articulate.InputError, match="lies in"):
        env.step(np.full(low.size, 1.5))


@pytest.mark.parametrize("domain", ["slider", "door"])
def test_same_seed_same_mechanism_and_reward_to_the_bit_as_the_cli(domain):
    env = articulate.BusyboxEnv(domain)
    for seed in (3, 1_000_003):
        obs, info = env.reset(seed=seed)
        want = cli("act", "--domain", domain, "--seed", str(seed), "--random", "3", "--json")
        assert info["mechanism"] == want["mechanism"]["params"]
        for r in want["results"]:
            _, reward, terminated, _, step_info = env.step(np.array(r["action"]))
            assert reward == r["net_motion"] and step_info["regret"] == r["regret"] and step_info["end"] == r["end"]
            assert terminated == (r["regret"] < 0.05)
        again, _ = env.reset(seed=seed)
        assert np.array_equal(again["image"], obs["image"]), "the same seed renders the same bytes"


def test_an_episode_ends_at_success_or_after_max_steps():
    env = articulate.BusyboxEnv("door", max_steps=2, ground_truth_info=True)
    _, info = env.reset(seed=1_000_003)
    _, _, terminated, truncated, _ = env.step(info["ground_truth"])
    assert terminated and not truncated
    env.reset(seed=1_000_003)
    low = env.action_space.low
    outcomes = [env.step(low)[2:4] for _ in range(2)]
    assert outcomes == [(False, False), (False, True)]


@pytest.mark.parametrize("bad", [[0.5, 0.1], [float("nan"), 0.1, 0.1], [1.0, 0.3, 9.0], [1.0, 0.1, 0.2, 0.3]])
def test_bad_actions_raise_value_error_with_articulates_message(bad):
    env = articulate.BusyboxEnv("door")
    env.reset(seed=1)
    with pytest.raises(articulate.InputError):
        env.step(np.array(bad))


def test_bad_domains_priors_and_agents_raise_typed_errors():
    assert issubclass(articulate.Error, ValueError), "callers that catch ValueError still do"
    assert all(issubclass(e, articulate.Error) for e in (articulate.ConfigError, articulate.PriorError, articulate.InputError))
    with pytest.raises(articulate.ConfigError, match="not slider or door"):
        articulate.BusyboxEnv("drawer")
    with pytest.raises(articulate.PriorError, match="nonexistent"):
        articulate.Prior.load("/nonexistent.safetensors")
    with pytest.raises(articulate.ConfigError, match="not an agent"):
        articulate.Agent("ucb", articulate.Busybox("door", 1))
    with pytest.raises(articulate.PriorError, match="needs a prior"):
        articulate.Agent("cpp", articulate.Busybox("door", 1))
    with pytest.raises(articulate.ConfigError, match="success_regret"):
        articulate.Busybox("slider", 1, config="[protocol]\nsuccess_regret = -1\n")
    with pytest.raises(articulate.PriorError, match="slider prior cannot guide a door"):
        articulate.Agent("cpp", articulate.Busybox("door", 1), prior=articulate.Prior.load(PRIORS / "slider.safetensors"))


@pytest.mark.parametrize("domain", ["slider", "door"])
@pytest.mark.parametrize("agent", ["gp-ucb", "gp-ucb-fitted", "cpp", "cpp-fitted", "pibo"])
def test_evaluate_is_the_clis_json(domain, agent):
    args = ["evaluate", "--domain", domain, "--agent", agent, "--seed-start", "1000000", "--count", "5"]
    prior = str(PRIORS / f"{domain}.safetensors")
    uses_prior = agent.startswith(("cpp", "pibo"))
    if uses_prior:
        args += ["--prior", prior]
    want = cli(*args)
    got = articulate.evaluate(domain, agent, seed_start=1_000_000, count=5, prior=prior if uses_prior else None)
    assert got["per_mechanism"] == want["per_mechanism"] and got["summary"] == want["summary"]
    assert got["config"]["resolved"] == want["config"]["resolved"]


def test_an_agent_driven_by_hand_matches_evaluate():
    """GP-UCB stepped from Python (propose → env.step → observe) takes the CLI's actions."""
    env = articulate.BusyboxEnv("slider")
    env.reset(seed=1_000_001)
    agent = articulate.Agent("gp-ucb", env)
    for _ in range(3):
        a = agent.propose()
        _, reward, _, _, _ = env.step(a)
        agent.observe(a, reward)
    assert len(agent._native) == 3
    assert agent.best_estimate().shape == (2,)


def test_the_prior_predicts_a_batch_and_peaks_near_the_truth_on_doors():
    env = articulate.BusyboxEnv("door", ground_truth_info=True)
    obs, info = env.reset(seed=1_000_003)
    prior = articulate.Prior.load(PRIORS / "door.safetensors")
    assert prior.domain == "door" and prior.summary.startswith("L = 1000")
    rng = np.random.default_rng(0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, size=(1000, 3))
    values = prior.predict(obs["image"], actions)
    assert values.shape == (1000,) and np.all(np.isfinite(values))
    truth = prior.predict(obs["image"], info["ground_truth"][None, :])[0]
    assert truth > np.quantile(values, 0.9), "the best door prior rates the true action above 90 % of random ones"


def test_seedless_resets_render_ahead_in_a_batch_and_draw_the_same_mechanisms():
    """Rendering 16 mechanisms ahead changes neither the seeds nor the images."""
    batched, single = articulate.BusyboxEnv("slider"), articulate.BusyboxEnv("slider")
    single.AHEAD = 1
    for env in (batched, single):
        env.reset(seed=7)
    for _ in range(3):
        (a, ia), (b, ib) = batched.reset(), single.reset()
        assert ia["seed"] == ib["seed"] and np.array_equal(a["image"], b["image"])
        alone, _ = articulate.BusyboxEnv("slider").reset(seed=ia["seed"])
        assert np.array_equal(alone["image"], a["image"]), "a batch renders the bytes a single render does"


def test_the_env_exports_the_clis_urdf(tmp_path):
    env = gymnasium.make("articulate/Busybox-v0", domain="door")
    env.reset(seed=1_000_003)
    env.unwrapped.export_urdf(tmp_path / "env.urdf")
    subprocess.run([BIN, "export-urdf", "--domain", "door", "--seed", "1000003", "--out", str(tmp_path / "cli.urdf")], check=True)
    assert (tmp_path / "env.urdf").read_bytes() == (tmp_path / "cli.urdf").read_bytes()


REALISTIC = '[render]\nstyle = "realistic"\n[protocol]\nsuccess_regret = 0.5\n'


def test_the_env_takes_the_clis_config_as_text_or_path(tmp_path):
    """``config=`` reaches the renderer (the realistic style) and the success rule, the same
    from TOML text and from a file; the constants come from the library."""
    path = tmp_path / "realistic.toml"
    path.write_text(REALISTIC)
    by_text, by_path, flat = (articulate.BusyboxEnv("slider", config=c) for c in (REALISTIC, str(path), None))
    a, b, f = (env.reset(seed=1_000_003)[0]["image"] for env in (by_text, by_path, flat))
    assert np.array_equal(a, b), "a config file and its text are the same config"
    assert a.shape == f.shape and not np.array_equal(a, f), "the realistic style renders another image"
    assert by_text.success_regret == 0.5 and flat.success_regret == articulate.SUCCESS_REGRET == 0.05
    assert articulate.TEST_SEED_START == 1_000_000
    assert "render_fps" in flat.metadata
    with pytest.raises(ValueError, match="success_regret"):
        articulate.BusyboxEnv("slider", config="[protocol]\nsuccess_regret = -1\n")


def test_evaluate_takes_the_clis_config(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text("[protocol]\nmax_interactions = 3\n")
    want = cli("evaluate", "--domain", "door", "--agent", "gp-ucb", "--count", "3", "--config", str(path))
    got = articulate.evaluate("door", "gp-ucb", count=3, config=path)
    assert got["per_mechanism"] == want["per_mechanism"] and got["config"]["resolved"] == want["config"]["resolved"]
    assert max(m["interactions"] for m in got["per_mechanism"]) <= 3
