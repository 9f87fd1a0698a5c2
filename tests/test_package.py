"""Package behaviour: MuJoCo's warnings go to logging, never to a file in the working directory."""

import logging
import os

import gymnasium as gym
import numpy as np
from conftest import unwrapped


def test_a_diverging_step_logs_a_warning_and_writes_no_mujoco_log(tmp_path, caplog):
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        env = unwrapped(gym.make("SpaceCapture-v0", scenario="training"))
        env.reset()
        with caplog.at_level(logging.WARNING, logger="space_capture.mujoco"):
            env.data.qvel[:] = np.nan  # force MuJoCo's bad-state warning
            _, _, terminated, _, info = env.step(np.zeros(5))
        assert terminated and info["diverged"]
        assert any("MuJoCo" in r.getMessage() for r in caplog.records)
        assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    finally:
        os.chdir(cwd)
