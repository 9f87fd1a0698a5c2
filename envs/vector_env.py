"""The native vector env of ``SpaceCapture-v0`` (beyond the paper).

``gym.make_vec("SpaceCapture-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds a :class:`SpaceCaptureVectorEnv`: N sub-envs whose physics advance together in C,
on a pool of threads, through ``mujoco.rollout`` (:class:`~space_capture.envs.core.Lockstep`).
Each sub-env is a :class:`~space_capture.envs.capture_env.SpaceCaptureEnv` whose own step
is the N = 1 case of the same functions (:mod:`~space_capture.envs.core`), so observations,
rewards, flags and ``info`` agree with N single envs.

* ``reset(seed=..., options={"scenario": [...]})``: one scenario for all, or a list of N
  (names, paths or :class:`~space_capture.envs.scenario.Scenario`; they must share
  ``control_dt``). ``seed`` seeds sub-env i with ``seed + i``.
* Autoreset follows Gymnasium's default ``NEXT_STEP`` mode: the step after a sub-env ends
  resets it (its action ignored) and returns its first observation, reward 0 and no flags.
* ``info`` holds the single env's keys, each an array over the sub-envs, with the
  ``_key`` masks of Gymnasium's vector convention.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from space_capture.envs import core
from space_capture.envs.capture_env import SpaceCaptureEnv
from space_capture.envs.observation import obs_dim
from space_capture.envs.scenario import load_scenario
from space_capture.errors import EnvError

_MISSING = object()
_TYPES = {bool: (bool, np.bool_), float: (int, float, np.number)}


def _kind(values) -> type:
    """The array type of an ``info`` key: bool, float or object."""
    present = [v for v in values if v is not _MISSING]
    if all(isinstance(v, (bool, np.bool_)) for v in present):
        return bool
    if all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool) for v in present):
        return float
    return object


class SpaceCaptureVectorEnv(VectorEnv):
    """N ``SpaceCapture-v0`` sub-envs stepped in lockstep (module docstring).

    Args:
        num_envs: the number of sub-envs N (>= 1).
        nthread: threads stepping the physics (default: ``min(N, os.cpu_count())``; 0 =
            the calling thread).
        max_episode_steps: the time limit of every sub-env [steps]; by default each
            truncates at its scenario's ``duration / control_dt``, as ``gym.make``'s
            ``TimeLimit`` does for the single env.
        **kwargs: the single env's constructor arguments (``scenario``, ``physics_dt``, the
            reward weights, ``torque_limit``, ``normalize_actions``, ...), shared by all.
            ``render_mode`` may be ``"rgb_array"``: :meth:`render` returns one frame per
            sub-env.
    """

    # an instance attribute in gymnasium (copied per env in __init__), so not a ClassVar
    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}  # noqa: RUF012

    def __init__(self, num_envs: int, nthread: int | None = None, max_episode_steps: int | None = None, **kwargs):
        if not (isinstance(num_envs, (int, np.integer)) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise EnvError(f"num_envs={num_envs!r} must be an integer >= 1")
        if kwargs.get("render_mode") not in (None, "rgb_array"):
            raise EnvError(f"render_mode={kwargs['render_mode']!r}: the vector env renders 'rgb_array' only")
        if nthread is None:
            nthread = min(int(num_envs), os.cpu_count() or 1)
        if not (isinstance(nthread, (int, np.integer)) and not isinstance(nthread, bool) and nthread >= 0):
            raise EnvError(f"nthread={nthread!r} must be an integer >= 0")
        self.num_envs = int(num_envs)
        if max_episode_steps is not None and not (
            isinstance(max_episode_steps, (int, np.integer)) and max_episode_steps >= 1
        ):
            raise EnvError(f"max_episode_steps={max_episode_steps!r} must be an integer >= 1")
        self.envs = [SpaceCaptureEnv(**kwargs) for _ in range(self.num_envs)]
        for env in self.envs:  # each sub-env truncates at its scenario's duration, or this
            env.time_limit_steps = None if max_episode_steps is None else int(max_episode_steps)
        first = self.envs[0]
        self.render_mode = kwargs.get("render_mode")
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.metadata, render_fps=first.metadata["render_fps"])
        self.lockstep = core.Lockstep(
            [e.model for e in self.envs], [e.data for e in self.envs], first.idx, first.semantics, nthread=int(nthread)
        )
        self._needs_reset = np.ones(self.num_envs, dtype=bool)
        self._kinds: dict = {}  # info key -> array type, learned from the first values
        self._obs = np.zeros((self.num_envs, obs_dim(first.base)))

    # -- Gymnasium vector API -------------------------------------------------------------
    def reset(self, *, seed: int | list | None = None, options: dict[str, Any] | None = None):
        seeds = self._seeds(seed)
        scenarios = self._scenarios(options)
        sub_options = dict(options or {})
        rows = []
        for i in range(self.num_envs):
            if scenarios is not None:
                sub_options["scenario"] = scenarios[i]
            rows.append((i, self._reset_sub(i, seeds[i], sub_options or None)))
        return self._obs.copy(), self._batch_infos(rows)

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise EnvError(f"actions must have shape ({self.num_envs}, 5), got {actions.shape}")
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        rows = []
        stepping = [i for i in range(self.num_envs) if not self._needs_reset[i]]
        for i in np.flatnonzero(self._needs_reset).tolist():  # NEXT_STEP autoreset
            rows.append((i, self._reset_sub(i)))
        for i, (obs, r, term, trunc, info) in zip(stepping, self.step_rows(stepping, actions[stepping]), strict=True):
            self._obs[i], rewards[i], terminated[i], truncated[i] = obs, r, term, trunc
            rows.append((i, info))
        self._needs_reset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, self._batch_infos(rows)

    def reset_rows(self, rows, scenarios, seeds=None) -> np.ndarray:
        """Reset sub-envs ``rows`` to ``scenarios`` (one each) without the vector API's
        bookkeeping; returns their observations (len(rows), obs_dim)."""
        for j, i in enumerate(rows):
            self._reset_sub(int(i), None if seeds is None else seeds[j], {"scenario": scenarios[j]})
        return self._obs[list(rows)].copy()

    def step_rows(self, rows, actions) -> list[tuple]:
        """Step sub-envs ``rows`` with ``actions`` (len(rows), 5) in lockstep, without
        autoreset; ``(obs, reward, terminated, truncated, info)`` per row, as the single
        env's ``step`` gives them."""
        rows = [int(i) for i in rows]
        if not rows:
            return []
        envs = [self.envs[i] for i in rows]
        try:
            taus = np.array([e._torques(a) for e, a in zip(envs, actions, strict=True)])
        except EnvError as exc:
            raise EnvError(f"sub-envs {rows}: {exc}") from None
        clearance, violated, diverged = self.lockstep.advance(rows, taus, [e._disturbance() for e in envs])
        return [e._outcome(taus[j], clearance[j], violated[j], diverged[j], truncate=True) for j, e in enumerate(envs)]

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs):
        self.lockstep.close()
        for env in self.envs:
            env.close()

    # -- helpers ----------------------------------------------------------------------------
    def _reset_sub(self, i: int, seed=None, options=None) -> dict:
        """Reset sub-env ``i`` (its observation into the batch, its state the lockstep's last
        finite one); returns its ``info``."""
        obs, info = self.envs[i].reset(seed=seed, options=options)
        self.lockstep.mark_good(i)
        self._obs[i] = obs
        self._needs_reset[i] = False
        return info

    def _batch_infos(self, rows: list) -> dict:
        """Gymnasium's vector ``info``: each key an array over the sub-envs (bool, float or
        object), with its ``_key`` mask of the sub-envs that reported it."""
        out: dict = {}
        if not rows:
            return out
        keys = dict.fromkeys(k for _, info in rows for k in info)
        index = np.array([i for i, _ in rows])
        for key in keys:
            values = [info.get(key, _MISSING) for _, info in rows]
            have = np.array([v is not _MISSING for v in values])
            kind = self._kinds.get(key) or self._kinds.setdefault(key, _kind(values))
            arr = (
                np.zeros(self.num_envs, dtype=kind)
                if kind is not object
                else np.full(self.num_envs, None, dtype=object)
            )
            mask = np.zeros(self.num_envs, dtype=bool)
            if kind is not object and not all(isinstance(v, _TYPES[kind]) for v in values if v is not _MISSING):
                kind, arr = object, np.full(self.num_envs, None, dtype=object)
            sel = index[have]
            arr[sel] = (
                [v for v in values if v is not _MISSING]
                if kind is object
                else np.array([v for v in values if v is not _MISSING], dtype=kind)
            )
            mask[sel] = True
            out[key], out["_" + key] = arr, mask
        return out

    def _seeds(self, seed) -> list:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise EnvError(f"seed: {len(seeds)} seeds for {self.num_envs} sub-envs")
        return seeds

    def _scenarios(self, options) -> list | None:
        if not options or "scenario" not in options:
            return None
        given = options["scenario"]
        if isinstance(given, (list, tuple)):
            if len(given) != self.num_envs:
                raise EnvError(f"options['scenario']: {len(given)} scenarios for {self.num_envs} sub-envs")
            return [load_scenario(s) for s in given]
        return [load_scenario(given)] * self.num_envs
