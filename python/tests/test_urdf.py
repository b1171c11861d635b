"""Busyboxes exported as URDF (`articulate export-urdf`) load unchanged in PyBullet and MuJoCo:
the one movable joint has the right type and range, and setting it to the ground-truth
interaction's final configuration (`articulate act --ground-truth --json`) moves the `handle`
link by that interaction's `net_motion`, within 2 mm, on 20 novel mechanisms per domain."""

import json
import os
import pathlib
import subprocess

import mujoco
import numpy as np
import pybullet as p
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = os.environ.get("ARTICULATE_BIN") or str(ROOT / os.environ.get("CARGO_TARGET_DIR", "target") / "debug" / "articulate")
SEEDS = range(1_000_000, 1_000_020)
KINDS = {"slider": ("prismatic", p.JOINT_PRISMATIC, mujoco.mjtJoint.mjJNT_SLIDE),
         "door": ("revolute", p.JOINT_REVOLUTE, mujoco.mjtJoint.mjJNT_HINGE)}


def articulate(*args):
    return subprocess.run([BIN, *args], check=True, capture_output=True, text=True).stdout


@pytest.fixture(scope="module", params=sorted(KINDS))
def exported(request, tmp_path_factory):
    """Each mechanism's URDF, its joint limits and the ground-truth interaction's result."""
    domain, out = request.param, tmp_path_factory.mktemp(request.param)
    cases = []
    for seed in SEEDS:
        path = out / f"{seed}.urdf"
        articulate("export-urdf", "--domain", domain, "--seed", str(seed), "--out", str(path))
        act = json.loads(articulate("act", "--domain", domain, "--seed", str(seed), "--ground-truth", "--json"))
        params = act["mechanism"]["params"]
        if domain == "slider":
            limits = (-params["range"] / 2, params["range"] / 2)
        else:
            limits = (0.0, 2.355) if params["flipped"] else (-2.355, 0.0)
        cases.append((seed, path, limits, act["results"][0]))
    return domain, cases


def test_pybullet_loads_the_joint_and_moves_the_handle_by_net_motion(exported):
    domain, cases = exported
    for seed, path, limits, result in cases:
        client = p.connect(p.DIRECT)
        try:
            body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
            info = [p.getJointInfo(body, j, physicsClientId=client) for j in range(p.getNumJoints(body, physicsClientId=client))]
            movable = [i for i in info if i[2] != p.JOINT_FIXED]
            assert len(movable) == 1 and movable[0][2] == KINDS[domain][1], (seed, info)
            assert np.allclose(movable[0][8:10], limits), (seed, movable[0][8:10], limits)
            handle = next(i[0] for i in info if i[12] == b"handle")
            at = lambda: np.array(p.getLinkState(body, handle, computeForwardKinematics=True, physicsClientId=client)[4])
            rest = at()
            p.resetJointState(body, movable[0][0], result["final_joint_position"], physicsClientId=client)
            moved = np.linalg.norm(at() - rest)
        finally:
            p.disconnect(client)
        assert abs(moved - result["net_motion"]) < 2e-3, (domain, seed, moved, result["net_motion"])


def test_mujoco_loads_the_joint_and_moves_the_handle_by_net_motion(exported):
    domain, cases = exported
    for seed, path, limits, result in cases:
        model = mujoco.MjModel.from_xml_path(str(path))
        data = mujoco.MjData(model)
        assert model.njnt == 1 and int(model.jnt_type[0]) == int(KINDS[domain][2]), (seed, model.njnt)
        assert np.allclose(model.jnt_range[0], limits), (seed, model.jnt_range[0], limits)
        handle = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "handle")
        assert handle >= 0, "the welded handle link stays a body of its own"
        mujoco.mj_forward(model, data)
        rest = data.xpos[handle].copy()
        data.qpos[0] = result["final_joint_position"]
        mujoco.mj_forward(model, data)
        moved = np.linalg.norm(data.xpos[handle] - rest)
        assert abs(moved - result["net_motion"]) < 2e-3, (domain, seed, moved, result["net_motion"])


def test_a_bad_output_path_is_a_clear_error():
    run = subprocess.run([BIN, "export-urdf", "--domain", "door", "--seed", "1", "--out", "/dev/null/x.urdf"],
                         capture_output=True, text=True)
    assert run.returncode != 0 and "/dev/null/x.urdf" in run.stderr, run.stderr
