"""Time limits by Gymnasium's rules: TimeLimit truncates at the scenario's duration, an
explicit max_episode_steps wins, TimeAwareObservation works, the bare env never truncates."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from conftest import unwrapped
from gymnasium.wrappers import TimeAwareObservation

from space_capture.envs import SpaceCaptureEnv, load_scenario
from space_capture.envs.time_limit import ScenarioTimeLimit, find_time_limit
from space_capture.errors import EnvError

LONG = load_scenario("training").with_(name="long", duration=8.0)  # 80 steps


def _spec(env: gym.Env) -> gym.envs.registration.EnvSpec:
    assert env.spec is not None
    return env.spec


def _length(env, seed=0, cap=1000):
    env.reset(seed=seed)
    for n in range(1, cap + 1):
        _, _, term, trunc, _ = env.step(np.zeros(5))
        if term or trunc:
            assert not term
            return n
    return None


def test_default_limit_is_the_scenario_duration_and_lives_in_the_spec():
    env = gym.make("SpaceCapture-v0")
    assert isinstance(find_time_limit(env), ScenarioTimeLimit)
    assert _spec(env).max_episode_steps == 50 and _length(env) == 50


def test_a_scenario_given_to_make_sets_the_limit():
    env = gym.make("SpaceCapture-v0", scenario=LONG)
    assert _spec(env).max_episode_steps == 80 and _length(env) == 80


def test_reset_with_another_scenario_follows_its_duration():
    env = gym.make("SpaceCapture-v0")
    env.reset(options={"scenario": LONG})
    assert _spec(env).max_episode_steps == 80 and _length(env) == 80
    env.reset(options={"scenario": "testing"})
    assert _length(env) == 50


def test_the_spec_read_before_a_reset_to_another_duration_follows_it_through_every_wrapper():
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("SpaceCapture-v0"))
    assert _spec(env).max_episode_steps == 50  # read, and so cached by each wrapper
    env.reset(options={"scenario": LONG})
    assert _spec(env).max_episode_steps == 80 and _spec(env.env).max_episode_steps == 80
    aware = TimeAwareObservation(env)  # made after the switch: the new limit bounds its time entry
    obs, _ = aware.reset(options={"scenario": LONG})
    for _ in range(79):
        obs, *_ = aware.step(np.zeros(5))
    assert obs[-1] == 79 and aware.observation_space.contains(obs)
    env.reset(options={"scenario": "testing"})
    assert _spec(env).max_episode_steps == 50


def test_the_spec_follows_a_reset_made_on_the_time_limit_itself_at_the_next_reset_through_the_stack():
    env = gym.make("SpaceCapture-v0")
    assert _spec(env).max_episode_steps == 50
    limit = find_time_limit(env)
    assert limit is not None
    limit.reset(options={"scenario": LONG})  # below the outer wrappers: they cannot know yet
    assert _spec(limit).max_episode_steps == 80
    env.reset(options={"scenario": LONG})
    assert _spec(env).max_episode_steps == 80


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_env_keeps_its_spec_and_follows_a_reset_to_another_duration(how):
    import copy

    env = gym.make("SpaceCapture-v0")
    clone = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    assert clone.unwrapped.spec is not None and _spec(clone).max_episode_steps == 50
    clone.reset(options={"scenario": LONG})
    assert _spec(clone).max_episode_steps == 80 and _length(clone) == 80  # a reset keeps the scenario


@pytest.mark.parametrize("steps", [20, 200])
def test_explicit_max_episode_steps_wins_before_and_past_the_duration(steps):
    env = gym.make("SpaceCapture-v0", scenario="testing", max_episode_steps=steps)
    assert type(find_time_limit(env)) is gym.wrappers.TimeLimit  # one limit, Gymnasium's own
    assert _spec(env).max_episode_steps == steps and _length(env) == steps
    assert unwrapped(env).horizon == steps


def test_a_failure_past_the_duration_still_pays_for_every_step_to_the_limit():
    env = gym.make("SpaceCapture-v0", max_episode_steps=200)
    env.reset()
    for _ in range(60):
        env.step(np.zeros(5))
    unwrapped(env).data.qvel[:] = 1e6  # the next step diverges
    _, reward, terminated, _, info = env.step(np.zeros(5))
    assert terminated and info["diverged"]
    assert float(reward) <= -unwrapped(env).worst_step_cost() * (200 - 61 + 1)


def test_time_aware_observation_reads_the_limit():
    env = TimeAwareObservation(gym.make("SpaceCapture-v0"))
    obs, _ = env.reset(seed=0)
    assert isinstance(env.observation_space, gym.spaces.Box)
    assert obs.shape == (36,) and env.observation_space.high[-1] == 50
    obs, *_ = env.step(np.zeros(5))
    assert obs[-1] == 1


def test_random_task_limit_follows_its_draws():
    env = gym.make("SpaceCaptureRandom-v0")
    assert _spec(env).max_episode_steps == 300  # 30 s envelope tumbles
    assert _length(env, seed=3) == 300
    short = gym.make("SpaceCaptureRandom-v0", suite="random")
    assert _spec(short).max_episode_steps == 50 and _length(short, seed=3) == 50


def test_the_bare_env_never_truncates_itself():
    env = SpaceCaptureEnv()
    env.reset()
    truncs = [env.step(np.zeros(5))[3] for _ in range(60)]
    assert not any(truncs) and env.horizon == 50


def test_vector_envs_and_pickles_keep_the_limit():
    venv = gym.make_vec("SpaceCapture-v0", num_envs=2, vectorization_mode="sync")
    venv.reset(seed=0)
    for _ in range(50):
        _, _, _, trunc, _ = venv.step(np.zeros((2, 5)))
    assert trunc.all()
    clone = pickle.loads(pickle.dumps(gym.make("SpaceCapture-v0", max_episode_steps=70)))
    assert clone.unwrapped.horizon == 70 and _length(clone) == 70


@pytest.mark.parametrize("steps", [0, -3, 2.5, "10", True, np.int64(9), 10**12])
def test_make_refuses_a_time_limit_that_is_not_a_python_int_above_zero(steps):
    """... nor one past MAX_CONTROL_STEPS, where a failure's penalty for the steps it skips
    could overflow (10**12 steps: -inf at step 63 with violation_penalty=1e300)."""
    with pytest.raises(EnvError, match=r"^max_episode_steps=.* must be a Python int in \[1, 1000000\]"):
        gym.make("SpaceCapture-v0", max_episode_steps=steps)
    if steps == 10**12:  # the vector env takes numpy integers, and the same bound
        with pytest.raises(EnvError, match=r"max_episode_steps="):
            gym.make_vec(
                "SpaceCapture-v0", num_envs=1, vectorization_mode="vector_entry_point", max_episode_steps=steps
            )


def test_make_with_minus_one_keeps_the_scenario_limit():
    spec = gym.make("SpaceCapture-v0", max_episode_steps=-1).spec
    assert spec is not None and spec.max_episode_steps == 50
