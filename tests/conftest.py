import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest

import space_capture  # noqa: F401  (registers SpaceCapture-v0)
from space_capture.envs import SpaceCaptureEnv


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def unwrapped(env: gym.Env) -> SpaceCaptureEnv:
    """The :class:`SpaceCaptureEnv` under Gymnasium's wrappers, checked and typed as one."""
    inner = env.unwrapped
    assert isinstance(inner, SpaceCaptureEnv), type(inner)
    return inner


@pytest.fixture
def env():
    e = unwrapped(gym.make("SpaceCapture-v0", scenario="training"))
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


def one_line_error(call, error: type[Exception]) -> str:
    """The message of the ``error`` that ``call()`` raises, checked to be one line."""
    with pytest.raises(error) as err:
        call()
    msg = str(err.value)
    assert "\n" not in msg, msg
    return msg


#: ``Scenario.with_`` changes that make the paper's training scenario strike the arm at once:
#: the arm stretched along x, 1 cm from a target spinning into it at 2 rad/s (a collision
#: in the first control step, from a start the env accepts)
STRUCK_AT_ONCE = {
    "q0": (0.0, 0.0, 0.0, 0.0, 0.0),
    "target_position": (2.9, 0.0, 0.0),
    "target_omega0": (0.0, 2.0, 0.0),
    "target_euler0": (0.0, 0.0, 0.0),
}
