"""The capture environment, its MJCF model, scenarios and the paper's reference dynamics."""

from space_capture.envs.capture_env import SpaceCaptureEnv
from space_capture.envs.envelope import envelope_scenario, envelope_suite, oracle
from space_capture.envs.floating import BASES
from space_capture.envs.generator import random_scenario, random_suite
from space_capture.envs.model import PAPER_JOINTS, Indices, PhysicalParameters, load_model
from space_capture.envs.observation import OBS_DIM, Observation
from space_capture.envs.random_env import SpaceCaptureRandomEnv
from space_capture.envs.scenario import Disturbance, Scenario, load_scenario, shipped_scenarios
from space_capture.envs.time_limit import ScenarioTimeLimit

ENV_ID = "SpaceCapture-v0"
RANDOM_ENV_ID = "SpaceCaptureRandom-v0"


def register_envs() -> None:
    """Register ``SpaceCapture-v0`` and ``SpaceCaptureRandom-v0`` with Gymnasium (idempotent)."""
    import gymnasium as gym

    # No fixed max_episode_steps and no registered wrapper (make_vec's native vector env
    # refuses one): the entry points apply the scenario's TimeLimit themselves, and an
    # explicit max_episode_steps wins (space_capture.envs.time_limit). No PassiveEnvChecker
    # unless asked (gym.make(..., disable_env_checker=False)): Gymnasium's marks its first
    # reset checked before calling the env, so after a refused first reset (a ScenarioError)
    # its first-step check fails with a TypeError of its own. The tests run Gymnasium's
    # check_env on both envs instead.
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="space_capture.envs.time_limit:make_env",
            vector_entry_point="space_capture.envs.vector_env:SpaceCaptureVectorEnv",
            disable_env_checker=True,
        )
    if RANDOM_ENV_ID not in gym.registry:
        gym.register(
            id=RANDOM_ENV_ID, entry_point="space_capture.envs.time_limit:make_random_env", disable_env_checker=True
        )


__all__ = [
    "BASES",
    "ENV_ID",
    "OBS_DIM",
    "PAPER_JOINTS",
    "RANDOM_ENV_ID",
    "Disturbance",
    "Indices",
    "Observation",
    "PhysicalParameters",
    "Scenario",
    "ScenarioTimeLimit",
    "SpaceCaptureEnv",
    "SpaceCaptureRandomEnv",
    "envelope_scenario",
    "envelope_suite",
    "load_model",
    "load_scenario",
    "oracle",
    "random_scenario",
    "random_suite",
    "register_envs",
    "shipped_scenarios",
]
