"""Time limits by Gymnasium's rules: ``gym.make`` truncates, the env never does.

``SpaceCapture-v0`` and ``SpaceCaptureRandom-v0`` register no fixed ``max_episode_steps``
(a scenario's duration sets it) and no additional wrapper (``make_vec``'s native vector
env refuses one); their entry points (:func:`make_env`, :func:`make_random_env`) apply the
limit:

* ``gym.make(ID)``, ``gym.make(ID, scenario="testing")``: a :class:`ScenarioTimeLimit`
  truncates after the scenario's ``duration / control_dt`` steps (50 for the paper's
  scenarios), re-read at every reset, so ``reset(options={"scenario": ...})`` and the random
  task's draws (30 s envelope tumbles) keep their own durations;
* ``gym.make(ID, max_episode_steps=N)``: Gymnasium's ``TimeLimit(N)`` truncates, also past
  the scenario's duration (the target keeps tumbling torque-free and ``d(t)`` goes on); the
  env is told ``N`` so that a failure's terminal cost covers every step up to it.

``env.spec.max_episode_steps`` is the limit in both cases, also after a reset to a scenario
of another duration (every wrapper above re-reads it), so
:class:`~gymnasium.wrappers.TimeAwareObservation` works (made after the reset that sets the
limit: it reads the limit once). Gymnasium's
``max_episode_steps=-1`` (no wrapper) cannot be told apart from no argument and gives the
scenario's limit; the bare :class:`~space_capture.envs.SpaceCaptureEnv` has none.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
from gymnasium.wrappers import TimeLimit

from space_capture.checks import is_count, short_repr
from space_capture.envs.scenario import MAX_CONTROL_STEPS
from space_capture.errors import EnvError

if TYPE_CHECKING:
    from types import FrameType

    from space_capture.envs.capture_env import SpaceCaptureEnv


class ScenarioTimeLimit(TimeLimit):
    """:class:`~gymnasium.wrappers.TimeLimit` at the current scenario's episode length
    (:attr:`SpaceCaptureEnv.episode_steps`), re-read at every reset."""

    def __init__(self, env: gym.Env):
        super().__init__(env, int(cast("SpaceCaptureEnv", env.unwrapped).episode_steps))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        out = super().reset(seed=seed, options=options)
        steps = int(cast("SpaceCaptureEnv", self.env.unwrapped).episode_steps)  # after the reset: its scenario
        if steps != self._max_episode_steps:
            self._max_episode_steps = steps
            self._cached_spec = None
        _forget_outer_specs(self, steps, sys._getframe(1))
        return out


def _forget_outer_specs(inner: gym.Wrapper, steps: int, frame: FrameType | None) -> None:
    """Gymnasium's wrappers cache a copy of the spec below them at its first read (``gym.make``'s
    ``OrderEnforcing`` at once): each wrapper of ``inner`` whose ``reset`` is on the call stack
    (``frame`` and its callers), the stack's wrappers above it, whose copy holds another limit
    than ``steps`` reads it again, so that ``env.spec.max_episode_steps`` follows a reset to a
    scenario of another duration (also one that went to ``inner`` directly, at the next reset
    through them)."""
    while frame is not None:
        outer = frame.f_locals.get("self")
        if isinstance(outer, gym.Wrapper) and outer is not inner and _wraps(outer, inner):
            cached = outer._cached_spec
            if cached is not None and cached.max_episode_steps != steps:
                outer._cached_spec = None
        frame = frame.f_back


def _wraps(outer: gym.Env, inner: gym.Env) -> bool:
    while isinstance(outer, gym.Wrapper):
        outer = outer.env
        if outer is inner:
            return True
    return False


def find_time_limit(env: gym.Env) -> TimeLimit | None:
    """The outermost :class:`~gymnasium.wrappers.TimeLimit` of a wrapper stack, if any."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, TimeLimit):
            return env
        env = env.env
    return None


def _explicit_max_episode_steps() -> int | None:
    """The ``max_episode_steps`` given to the ``gymnasium.make`` call that is building this
    env, if any. Gymnasium hands an entry point only the env's kwargs and applies its own
    ``TimeLimit`` afterwards, so the entry point looks it up in that call's frame (the
    tests pin this to every supported Gymnasium)."""
    frame: FrameType | None = sys._getframe(1)
    while frame is not None:
        code = frame.f_code
        if code.co_name == "make" and frame.f_globals.get("__name__") == "gymnasium.envs.registration":
            steps = frame.f_locals.get("max_episode_steps")
            if steps is None or (steps == -1 and not isinstance(steps, bool)):
                return None
            # Gymnasium's TimeLimit takes an int; the bound keeps a failure's penalty finite
            if not (is_count(steps) and isinstance(steps, int) and 0 < steps <= MAX_CONTROL_STEPS):
                raise EnvError(
                    f"max_episode_steps={short_repr(steps)} must be a Python int in [1, {MAX_CONTROL_STEPS}] "
                    "(or None, or -1 for the scenario's own limit)"
                )
            return int(steps)
        frame = frame.f_back
    return None


def with_time_limit(env: gym.Env) -> gym.Env:
    """A :class:`ScenarioTimeLimit` around ``env`` unless ``gym.make`` was given
    ``max_episode_steps``: then Gymnasium's ``TimeLimit`` truncates and the env is told the
    limit (module docstring)."""
    explicit = _explicit_max_episode_steps()
    if explicit is None:
        return ScenarioTimeLimit(env)
    cast("SpaceCaptureEnv", env.unwrapped).time_limit_steps = explicit
    return env


def make_env(**kwargs) -> gym.Env:
    """Entry point of ``SpaceCapture-v0``."""
    from space_capture.envs.capture_env import SpaceCaptureEnv

    return with_time_limit(SpaceCaptureEnv(**kwargs))


def make_random_env(**kwargs) -> gym.Env:
    """Entry point of ``SpaceCaptureRandom-v0``."""
    from space_capture.envs.random_env import SpaceCaptureRandomEnv

    return with_time_limit(SpaceCaptureRandomEnv(**kwargs))
