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

import contextlib
import os
from typing import Any, NamedTuple

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from space_capture.checks import is_count, short_repr
from space_capture.envs import core
from space_capture.envs.capture_env import SpaceCaptureEnv, check_options, check_seed, torque_of_action
from space_capture.envs.observation import obs_dim
from space_capture.envs.scenario import MAX_CONTROL_STEPS, load_scenario
from space_capture.errors import ActionError, EnvError, ResetNeededError, SpaceCaptureError

_TYPES: dict[type, tuple] = {bool: (bool, np.bool_), float: (int, float, np.number)}


def _column(value, n: int) -> np.ndarray:
    """An info value as an array over ``n`` sub-envs: a sub-env's one value, or an array."""
    if n == 1 and not (isinstance(value, np.ndarray) and value.shape == (1,)):
        out = np.empty(1, dtype=object)
        out[0] = value
        return out
    return value


def _numeric(values: np.ndarray, kind: type) -> bool:
    """Whether a column of a numeric dtype holds values of ``kind`` (bool or float)."""
    return values.dtype == np.bool_ if kind is bool else values.dtype.kind in "fiu"


def _fits(values: np.ndarray, kind: type) -> bool:
    """Whether an info column holds values of ``kind`` (bool or float) only."""
    if values.dtype != object:
        return _numeric(values, kind)
    return all(isinstance(v, _TYPES[kind]) and not (kind is float and isinstance(v, bool)) for v in values)


def _kind_of(columns: list) -> type:
    """The array type of an ``info`` key, from its first columns: bool, float or object."""
    for kind in (bool, float):
        if all(_fits(c, kind) for c in columns):
            return kind
    return object


#: The most sub-envs a vector env holds: each has its own model, data and env (about a
#: megabyte), so that an unbounded count cannot exhaust the memory.
MAX_NUM_ENVS = 16_384
#: The most physics threads (each holds a scratch ``MjData``).
MAX_THREADS = 512


class _RowsConsts(NamedTuple):
    """What :meth:`SpaceCaptureVectorEnv.step_batch` reads per sub-env of a set of rows,
    constant from their resets on: the sub-envs, the motors' range [N m], the control steps
    [s], the time limits [steps] and the disturbances."""

    envs: list
    lo: np.ndarray
    hi: np.ndarray
    dt: np.ndarray
    horizon: np.ndarray
    disturbances: list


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
        if not (is_count(num_envs) and 1 <= num_envs <= MAX_NUM_ENVS):
            raise EnvError(f"num_envs={short_repr(num_envs)} must be an integer in [1, {MAX_NUM_ENVS}]")
        if kwargs.get("render_mode") not in (None, "rgb_array"):
            raise EnvError(f"render_mode={kwargs['render_mode']!r}: the vector env renders 'rgb_array' only")
        if nthread is None:
            nthread = min(int(num_envs), os.cpu_count() or 1)
        if not (is_count(nthread) and nthread <= MAX_THREADS):
            raise EnvError(f"nthread={short_repr(nthread)} must be an integer in [0, {MAX_THREADS}]")
        self.num_envs = int(num_envs)
        if max_episode_steps is not None and not (
            is_count(max_episode_steps) and 1 <= max_episode_steps <= MAX_CONTROL_STEPS
        ):
            raise EnvError(
                f"max_episode_steps={short_repr(max_episode_steps)} must be an integer in [1, {MAX_CONTROL_STEPS}] "
                "(or None)"
            )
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
        self._started = False  # until the first reset
        self._kinds: dict = {}  # info key -> array type, learned from the first values
        self._obs = np.zeros((self.num_envs, obs_dim(first.base)))
        self._jacs = np.zeros((self.num_envs, 3, first.model.nv))  # end-effector Jacobians (scratch)
        # each sub-env's constants of an episode, read at its reset (_reset_sub): the motors'
        # range [N m], the control step [s], the time limit [steps] and the disturbance
        self._lo, self._hi = (np.zeros((self.num_envs, 5)) for _ in range(2))
        self._dt = np.zeros(self.num_envs)
        self._horizon = np.zeros(self.num_envs, dtype=int)
        self._disturbances: list = [None] * self.num_envs
        self._consts: dict[tuple, _RowsConsts] = {}  # per set of rows stepped together

    # -- Gymnasium vector API -------------------------------------------------------------
    def reset(self, *, seed: int | list | None = None, options: dict[str, Any] | None = None):
        self._check_open()
        check_options(options)
        seeds = self._seeds(seed)
        scenarios = self._scenarios(options)
        sub_options = dict(options or {})
        self._started = False  # until every sub-env has reset: a refused one leaves none steppable
        parts = []
        with self._all_or_none(range(self.num_envs)):
            for i in range(self.num_envs):
                if scenarios is not None:
                    sub_options["scenario"] = scenarios[i]
                parts.append((np.array([i]), self._reset_sub(i, seeds[i], sub_options or None)))
        self._started = True
        return self._obs.copy(), self._batch_infos(parts)

    def step(self, actions):
        self._check_open()
        if not self._started:
            raise ResetNeededError("step() before reset(): call reset() first")
        given = actions
        try:
            actions = np.asarray(actions)
        except (TypeError, ValueError, OverflowError):
            raise ActionError(f"actions must be an array ({self.num_envs}, 5), got {short_repr(given)}") from None
        if actions.shape[:1] != (self.num_envs,):
            got = f"shape {actions.shape}" if actions.ndim else short_repr(given)
            raise ActionError(f"actions must have shape ({self.num_envs}, 5) [N m, paper order], got {got}")
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        parts = []
        stepping = np.flatnonzero(~self._needs_reset)
        for i in np.flatnonzero(self._needs_reset).tolist():  # NEXT_STEP autoreset
            parts.append((np.array([i]), self._reset_sub(i)))
        if len(stepping):
            obs, r, term, trunc, info = self.step_batch(stepping, actions[stepping])
            self._obs[stepping], rewards[stepping], terminated[stepping], truncated[stepping] = obs, r, term, trunc
            parts.append((stepping, info))
        self._needs_reset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, self._batch_infos(parts)

    def reset_rows(self, rows, scenarios, seeds=None) -> np.ndarray:
        """Reset sub-envs ``rows`` to ``scenarios`` (one each) without the vector API's
        bookkeeping; returns their observations (len(rows), obs_dim)."""
        with self._all_or_none(rows):
            for j, i in enumerate(rows):
                self._reset_sub(int(i), None if seeds is None else seeds[j], {"scenario": scenarios[j]})
        return self._obs[list(rows)].copy()

    @contextlib.contextmanager
    def _all_or_none(self, rows):
        """A reset of several sub-envs that one of them refuses leaves every one of them with
        the scenario it had and needing a reset (as a refused single env is left)."""
        rows = [int(i) for i in rows]
        previous = [self.envs[i].scenario for i in rows]
        try:
            yield
        except BaseException:
            for i, scenario in zip(rows, previous, strict=True):
                self.envs[i].scenario = scenario
                self.envs[i]._reset_needed = True
            raise

    def step_batch(self, rows, actions) -> tuple:
        """Step sub-envs ``rows`` with ``actions`` (len(rows), 5) in lockstep, without
        autoreset: ``(obs, reward, terminated, truncated, info)``, each an array over the
        rows (``info`` one array per key), with the single env's values
        (:func:`~space_capture.envs.core.outcome_rows`)."""
        rows = rows.astype(np.int64, copy=False).tolist() if isinstance(rows, np.ndarray) else [int(i) for i in rows]
        k = len(rows)
        if not k:
            raise EnvError("step_batch: rows=[] names no sub-env (step_rows([]) steps none and returns [])")
        c = self._rows_consts(rows)
        taus = self._torques(c.envs, rows, actions, c.lo, c.hi)
        lockstep, first = self.lockstep, self.envs[0]
        clearance, violated, diverged = lockstep.advance(rows, taus, c.disturbances)
        obs = lockstep.observe(rows, self._jacs[:k], first.base_idx)
        reward, terminated, truncated, info = core.outcome_rows(
            first.semantics, [e._episode for e in c.envs], obs, lockstep.clock(k), taus, c.lo, c.hi, c.dt,
            clearance, violated, diverged, c.horizon, truncate=True,
        )  # fmt: skip
        return obs, reward, terminated, truncated, info

    def _rows_consts(self, rows: list) -> _RowsConsts:
        """The :class:`_RowsConsts` of sub-envs ``rows`` (:func:`~space_capture.envs.core.per_row_set`),
        gathered until one of them resets (:meth:`_reset_sub` forgets them all)."""

        def build() -> _RowsConsts:
            envs, disturbances = [self.envs[i] for i in rows], [self._disturbances[i] for i in rows]
            return _RowsConsts(envs, self._lo[rows], self._hi[rows], self._dt[rows], self._horizon[rows], disturbances)

        return core.per_row_set(self._consts, rows, build)

    def step_rows(self, rows, actions) -> list[tuple]:
        """:meth:`step_batch` as one ``(obs, reward, terminated, truncated, info)`` per row,
        as the single env's ``step`` gives them."""
        if len(rows) == 0:
            return []
        obs, reward, terminated, truncated, info = self.step_batch(rows, actions)
        return [
            (obs[j], float(reward[j]), bool(terminated[j]), bool(truncated[j]), core.row_info(info, j))
            for j in range(len(obs))
        ]

    def _torques(self, envs, rows, actions, lo, hi) -> np.ndarray:
        """The rows' checked torques [N m] (k, 5): at once for a finite float array of the
        right shape, else row by row with the single env's checks and messages."""
        a = actions if isinstance(actions, np.ndarray) else None
        unreset = [r for r, e in zip(rows, envs, strict=True) if e._reset_needed]
        if unreset:  # a refused reset (reset_rows raised) leaves its sub-env nothing to step
            raise EnvError(f"sub-envs {unreset}: step before a successful reset: reset them first")
        fast = (
            a is not None
            and a.dtype.kind == "f"
            and a.shape == (len(envs), 5)
            and not any(e._episode.terminated for e in envs)
            and bool(np.isfinite(a).all())
        )
        if not fast:
            if a is not None and a.dtype != object and a.shape != (len(envs), 5):
                raise ActionError(f"actions must have shape ({len(envs)}, 5) [N m, paper order], got shape {a.shape}")
            try:
                given = len(actions)
            except TypeError:  # a scalar, None
                given = None
            if given != len(envs):
                raise ActionError(f"actions must hold one action per row ({len(envs)}), got {short_repr(actions)}")
            out = []
            for r, e, x in zip(rows, envs, actions, strict=True):
                try:  # the first bad row named, with the single env's message and kind
                    out.append(e._torques(x))
                except ActionError as exc:
                    raise ActionError(f"sub-env {r}: {exc}") from None
                except (EnvError, ValueError) as exc:  # a step the env refuses (after its termination)
                    raise EnvError(f"sub-env {r}: {exc}") from None
            return np.array(out).reshape(-1, 5)
        a = np.asarray(a, dtype=np.float64)
        return torque_of_action(a, lo, hi) if self.envs[0].normalize_actions else a.copy()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return tuple(env.render() for env in self.envs)

    # -- pickling: the sub-envs (each with its state) and the bookkeeping; the lockstep is
    # rebuilt on the unpickled sub-envs' models and datas (its thread pool does not copy)
    def __getstate__(self) -> dict:
        state = {k: v for k, v in self.__dict__.items() if k != "lockstep"}
        return state | {"_nthread": self.lockstep.nthread, "_lockstep_open": not self.lockstep.closed}

    def __setstate__(self, state: dict) -> None:
        nthread, is_open = state.pop("_nthread"), state.pop("_lockstep_open")
        self.__dict__.update(state)
        first = self.envs[0]
        self.lockstep = core.Lockstep(
            [e.model for e in self.envs], [e.data for e in self.envs], first.idx, first.semantics, nthread=nthread
        )
        if not is_open:
            self.lockstep.close()

    def close_extras(self, **kwargs):
        # also for a vector env whose construction was refused half-way (Gymnasium's __del__
        # closes it): what was built is closed, nothing raises
        lockstep = getattr(self, "lockstep", None)
        if lockstep is not None:
            lockstep.close()
        for env in getattr(self, "envs", ()):
            env.close()

    # -- helpers ----------------------------------------------------------------------------
    def _reset_sub(self, i: int, seed=None, options=None) -> dict:
        """Reset sub-env ``i`` (its observation into the batch, its state the lockstep's last
        finite one); returns its ``info``."""
        env = self.envs[i]
        try:
            obs, info = env.reset(seed=seed, options=options)
        except SpaceCaptureError as exc:  # which sub-env refused (as a refused step names it)
            if self.num_envs == 1:
                raise
            raise type(exc)(f"sub-env {i}: {exc}") from None
        self.lockstep.mark_good(i)
        (self._lo[i], self._hi[i]), self._dt[i] = env.torque_bounds, env.dt
        self._horizon[i], self._disturbances[i] = env.horizon, env._disturbance()
        self._consts.clear()  # row i's constants and episode are new
        self._obs[i] = obs
        self._needs_reset[i] = False
        return info

    def _batch_infos(self, parts: list) -> dict:
        """Gymnasium's vector ``info``: each key an array over the sub-envs (bool, float or
        object), with its ``_key`` mask of the sub-envs that reported it. ``parts`` are
        ``(sub-env indices, info)`` pairs: an info of one sub-env (a dict of values) or of
        several (a dict of arrays over them, :meth:`step_batch`'s)."""
        out: dict = {}
        keys = dict.fromkeys(k for _, info in parts for k in info)
        # one part of every sub-env (a step without resets): its bool and float columns as they are
        every = len(parts) == 1 and len(parts[0][0]) == self.num_envs
        everyone = np.ones(self.num_envs, dtype=bool)
        for key in keys:
            if every:  # the common case: a numeric column of the type this key had before
                v, kind = parts[0][1][key], self._kinds.get(key)
                if kind is not None and kind is not object and isinstance(v, np.ndarray) and _numeric(v, kind):
                    out[key], out["_" + key] = v.astype(kind), everyone.copy()
                    continue
            got = [(index, _column(info[key], len(index))) for index, info in parts if key in info]
            kind = self._kinds.get(key) or self._kinds.setdefault(key, _kind_of([v for _, v in got]))
            if kind is not object and not all(_fits(v, kind) for _, v in got):
                kind = object
            if every and kind is not object:
                out[key], out["_" + key] = got[0][1].astype(kind), everyone.copy()
                continue
            arr = np.full(self.num_envs, None, dtype=object) if kind is object else np.zeros(self.num_envs, dtype=kind)
            mask = np.zeros(self.num_envs, dtype=bool)
            for index, v in got:
                arr[index] = v if kind is not object or v.dtype == object else v.tolist()
                mask[index] = True
            out[key], out["_" + key] = arr, mask
        return out

    def _check_open(self) -> None:
        if self.closed:
            raise EnvError("the vector env is closed: make a new one")

    def _seeds(self, seed) -> list:
        """One seed per sub-env: None, a whole number s >= 0 (sub-env i gets s + i), or a
        list or tuple of N of them (Gymnasium's vector convention)."""
        if seed is None:
            return [None] * self.num_envs
        if not isinstance(seed, (list, tuple, np.ndarray)):
            if not is_count(seed):
                raise EnvError(
                    f"seed={short_repr(seed)} must be None, a whole number >= 0 or a list of {self.num_envs} of them"
                )
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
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
