"""The native vector env (envs/vector_env.py): N sub-envs in lockstep agree with N single
envs bit for bit, over whole episodes, failing ones included."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import unwrapped

import space_capture  # noqa: F401
from space_capture.controllers import make_controller
from space_capture.envs.envelope import envelope_suite
from space_capture.envs.generator import random_suite
from space_capture.envs.vector_env import SpaceCaptureVectorEnv
from space_capture.errors import EnvError

KEYS = (
    "J",
    "effort",
    "min_clearance",
    "collided",
    "joint_limit_violated",
    "diverged",
    "captured",
    "tracking_error",
    "reward_tracking",
    "reward_effort",
    "reward_penalty",
)


def _scenarios():
    # the paper's two, two random ones, and an envelope tumble the direct reference collides in
    return ["training", "testing", *random_suite(2, 11), envelope_suite(5, 42, duration=10.0)[0]]


def test_make_vec_builds_the_native_vector_env():
    venv = gym.make_vec("SpaceCapture-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, SpaceCaptureVectorEnv)
    assert venv.observation_space.shape == (3, 35) and venv.action_space.shape == (3, 5)
    venv.close()


@pytest.mark.parametrize("nthread", [0, 2])
def test_vector_env_agrees_with_single_envs_over_whole_episodes(nthread):
    scen = _scenarios()
    n = len(scen)
    venv = SpaceCaptureVectorEnv(n, nthread=nthread, divergence_speed=50.0)
    singles = [gym.make("SpaceCapture-v0", scenario=s, divergence_speed=50.0) for s in scen]
    vobs, _ = venv.reset(options={"scenario": scen})
    obs = np.array([e.reset()[0] for e in singles])
    np.testing.assert_array_equal(vobs, obs)
    ctrls = [make_controller("fis-clik") for _ in range(n)]
    for c, e in zip(ctrls, singles, strict=True):
        c.reset(unwrapped(e).scenario)
    done = np.zeros(n, dtype=bool)
    flags = set()
    for _ in range(max(unwrapped(e).scenario.n_steps for e in singles)):
        acts = np.array([c(o) if not dn else np.zeros(5) for c, o, dn in zip(ctrls, obs, done, strict=True)])
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(acts)
        for i, e in enumerate(singles):
            if done[i]:
                continue
            o, r, term, trunc, info = e.step(acts[i])
            assert np.array_equal(vobs[i], o) and vrew[i] == r
            assert (vterm[i], vtrunc[i]) == (term, trunc)
            for k in KEYS:
                assert vinfo["_" + k][i] and vinfo[k][i] == info[k], k
            flags |= {k for k in ("collided", "diverged", "captured") if info[k]}
            obs[i] = o
            done[i] = term or trunc
        if done.all():
            break
    assert done.all()
    assert {"collided", "captured"} <= flags  # failing and successful episodes were compared


def test_sub_envs_autoreset_on_the_next_step():
    venv = SpaceCaptureVectorEnv(2, nthread=0, divergence_speed=1.0)
    first, _ = venv.reset()
    _, _, term, _, info = venv.step(np.array([[0, 0, 0, 0, 1000.0], [0, 0, 0, 0, 0]]))
    assert term[0] and info["diverged"][0] and not term[1]
    obs, rew, term, trunc, info = venv.step(np.zeros((2, 5)))
    np.testing.assert_array_equal(obs[0], first[0])  # reset, its action ignored
    assert rew[0] == 0.0 and not term[0] and not trunc[0] and info["time"][0] == 0.0
    assert info["time"][1] > 0.1


def test_seeds_and_scenarios_per_sub_env():
    venv = SpaceCaptureVectorEnv(2, nthread=0)
    _obs, info = venv.reset(options={"scenario": ["training", "testing"]})
    assert list(info["scenario"]) == ["training", "testing"]
    with pytest.raises(EnvError, match="3 scenarios for 2"):
        venv.reset(options={"scenario": ["training"] * 3})
    with pytest.raises(EnvError, match="num_envs"):
        SpaceCaptureVectorEnv(0)
    with pytest.raises(EnvError, match="actions must have shape"):
        venv.step(np.zeros((3, 5)))
