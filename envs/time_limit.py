"""Time limits by Gymnasium's rules: ``gym.make`` truncates, the env never does.

``SpaceCapture-v0`` and ``SpaceCaptureRandom-v0`` register no fixed ``max_episode_steps``
(a scenario's duration sets it) but one additional wrapper, :func:`scenario_time_limit`,
which ``gym.make`` applies after its own :class:`~gymnasium.wrappers.TimeLimit`:

* ``gym.make(ID)``, ``gym.make(ID, scenario="testing")``: a :class:`ScenarioTimeLimit`
  truncates after the scenario's ``duration / control_dt`` steps (50 for the paper's
  scenarios), re-read at every reset, so ``reset(options={"scenario": ...})`` and the random
  task's draws (30 s envelope tumbles) keep their own durations;
* ``gym.make(ID, max_episode_steps=N)``: Gymnasium's ``TimeLimit(N)`` truncates, also past
  the scenario's duration (the target keeps tumbling torque-free and ``d(t)`` goes on); the
  env is told ``N`` so that a failure's terminal cost covers every step up to it.

``env.spec.max_episode_steps`` is the limit in both cases, so
:class:`~gymnasium.wrappers.TimeAwareObservation` works. Gymnasium's
``max_episode_steps=-1`` (no wrapper) cannot be told apart from no argument and gives the
scenario's limit; the bare :class:`~space_capture.envs.SpaceCaptureEnv` has none.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.wrappers import TimeLimit

#: ``gymnasium.register(..., additional_wrappers=(WRAPPER_SPEC,))``
ENTRY_POINT = "space_capture.envs.time_limit:scenario_time_limit"


class ScenarioTimeLimit(TimeLimit):
    """:class:`~gymnasium.wrappers.TimeLimit` at the current scenario's episode length
    (:attr:`SpaceCaptureEnv.episode_steps`), re-read at every reset."""

    def __init__(self, env: gym.Env):
        super().__init__(env, int(env.unwrapped.episode_steps))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        out = super().reset(seed=seed, options=options)
        steps = int(self.env.unwrapped.episode_steps)  # after the reset: its scenario
        if steps != self._max_episode_steps:
            self._max_episode_steps = steps
            self._cached_spec = None
        return out


def find_time_limit(env: gym.Env) -> TimeLimit | None:
    """The outermost :class:`~gymnasium.wrappers.TimeLimit` of a wrapper stack, if any."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, TimeLimit):
            return env
        env = env.env
    return None


def scenario_time_limit(env: gym.Env) -> gym.Env:
    """The registered wrapper: a :class:`ScenarioTimeLimit` unless ``gym.make`` was given
    ``max_episode_steps``, whose limit the env then learns (module docstring)."""
    explicit = find_time_limit(env)
    if explicit is None:
        return ScenarioTimeLimit(env)
    env.unwrapped.time_limit_steps = int(explicit._max_episode_steps)
    return env


def wrapper_spec():
    """The :class:`~gymnasium.envs.registration.WrapperSpec` of :func:`scenario_time_limit`."""
    from gymnasium.envs.registration import WrapperSpec

    return WrapperSpec(name="ScenarioTimeLimit", entry_point=ENTRY_POINT, kwargs={})
