import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest

import space_capture  # noqa: F401  (registers SpaceCapture-v0)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def env():
    e = gym.make("SpaceCapture-v0", scenario="training").unwrapped
    yield e
    e.close()


def full_mass_matrix(m, d, out):
    """``mj_fullM`` into ``out`` under both signatures: MuJoCo 4 takes ``(m, d, dst)``, the
    3.x floor ``(m, dst, qM)``."""
    import mujoco

    try:
        mujoco.mj_fullM(m, d, out)
    except TypeError:
        mujoco.mj_fullM(m, out, d.qM)
    return out
