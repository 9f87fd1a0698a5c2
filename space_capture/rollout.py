"""Episode roll-outs and their metrics, all in one place (eq. 34 and the success test)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from space_capture.checks import is_real, short_repr
from space_capture.envs.capture_env import action_of_torque, torque_ranges
from space_capture.envs.observation import OBS_DIM, SLICES
from space_capture.errors import ControllerError, SpaceCaptureError

#: Keys of :meth:`RolloutResult.summary` -- the ``bench --json`` contract.
SUMMARY_KEYS = (
    "scenario",
    "controller",
    "J",
    "final_error_m",
    "max_error_last_1s_m",
    "min_clearance_m",
    "collided",
    "joint_limit_violated",
    "diverged",
    "success",
    "wall_time_s",
    "captured",
    "capture_time_s",
    "trajectory",
)
#: Keys added to the summary on the free-floating base only (the fixed-base contract is unchanged).
FLOATING_SUMMARY_KEYS = ("base", "base_drift_m")


@dataclass(frozen=True)
class RolloutResult:
    """Histories and metrics of one episode. Histories hold one row per sample time
    (the reset state plus one per control step); ``tau`` one row per step."""

    scenario: str
    controller: str
    t: np.ndarray  # [s], (n+1,)
    q: np.ndarray  # [rad], (n+1, 5)
    qdot: np.ndarray  # [rad/s], (n+1, 5)
    tau: np.ndarray  # [N m], (n, 5), as applied
    error: np.ndarray  # |x_C - x_e| [m], (n+1,)
    error_vec: np.ndarray  # x_C - x_e [m], (n+1, 3)
    ee_pos: np.ndarray  # [m], (n+1, 3)
    capture_pos: np.ndarray  # [m], (n+1, 3)
    target_quat: np.ndarray  # (n+1, 4)
    clearance: np.ndarray  # min arm-target distance over each step [m], (n+1,)
    cp_op_distances: np.ndarray | None  # controller's d_jk [m], (n, 3, 2), if it reports them
    J: float  # eq. 34 without the penalty: sum of tau^T tau dt [N^2 m^2 s]
    final_error_m: float
    max_error_last_1s_m: float
    min_clearance_m: float
    collided: bool
    joint_limit_violated: bool
    diverged: bool
    success: bool
    wall_time_s: float
    failure: str | None = None  # text of a controller exception, when caught
    frames: list = field(default_factory=list, repr=False)
    captured: bool = False  # the env's capture test (space_capture.envs.capture)
    capture_time_s: float | None = None
    speed_error: np.ndarray | None = None  # |v_C - v_e| [m/s], (n+1,)
    x_d: np.ndarray | None = None  # the trajectory's reference [m], (n, 3), when reported
    phase: tuple[str, ...] = ()  # the planner's phase at each control step, (n,)
    window: tuple[tuple[float, float] | None, ...] = ()  # its window (open, close) [s], (n,)
    trajectory: str = "direct"  # the controller's reference (controllers.trajectory)
    base: str = "fixed"  # the env's base (envs.floating)
    base_pos: np.ndarray | None = None  # free-floating base: servicer centre [m], (n+1, 3)

    @property
    def base_drift_m(self) -> float:
        """Largest distance of the servicer's centre from its start [m] (0 on the fixed base)."""
        if self.base_pos is None:
            return 0.0
        return float(np.max(np.linalg.norm(self.base_pos - self.base_pos[0], axis=1)))

    def summary(self) -> dict[str, Any]:
        """The metrics under the ``bench --json`` contract keys (JSON-serialisable)."""
        return {
            "scenario": self.scenario,
            "controller": self.controller,
            "J": float(self.J),
            "final_error_m": float(self.final_error_m),
            "max_error_last_1s_m": float(self.max_error_last_1s_m),
            "min_clearance_m": float(self.min_clearance_m),
            "collided": bool(self.collided),
            "joint_limit_violated": bool(self.joint_limit_violated),
            "diverged": bool(self.diverged),
            "success": bool(self.success),
            "wall_time_s": float(self.wall_time_s),
            "captured": bool(self.captured),
            "capture_time_s": None if self.capture_time_s is None else float(self.capture_time_s),
            "trajectory": self.trajectory,
        } | ({} if self.base == "fixed" else {"base": self.base, "base_drift_m": self.base_drift_m})

    @property
    def failed(self) -> bool:
        """A joint-limit violation, a collision, divergence or a controller failure."""
        return self.collided or self.joint_limit_violated or self.diverged or self.failure is not None


def effort(tau: np.ndarray, dt: float) -> float:
    """Eq. 34 without the penalty, ``sum tau^T tau dt`` over the applied torques (steps, 5)
    [N^2 m^2 s]."""
    return float(np.sum(tau * tau) * dt)


def _torques_of(output) -> np.ndarray:
    """A policy's output as torques [N m] (float64), or a one-line :class:`ControllerError`
    naming what it returned."""
    try:
        return np.asarray(output, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ControllerError(f"the controller returned {short_repr(output, 80)}, not 5 torques [N m]") from None


def rollout(
    env,
    controller,
    *,
    scenario=None,
    success_tolerance: float = 0.02,
    settle_time: float = 1.0,
    render: bool = False,
    stop_on_failure: bool = False,
    catch_errors: bool = False,
) -> RolloutResult:
    """Run one episode of ``controller`` on ``env`` and measure it.

    ``controller`` maps an observation to torques [N m] (a
    :class:`~space_capture.controllers.base.Controller`, or any callable; its ``reset``, if
    it has one, is called with the scenario first). ``success`` means the end-effector
    stayed within ``success_tolerance`` [m] of the capture point at every sample of the
    last ``settle_time`` [s], with no joint-limit violation, no collision and no
    divergence. With ``stop_on_failure`` the episode stops at the first violation (the GA
    does this: the penalty is already certain). With ``catch_errors`` an exception from the
    controller ends the episode as ``diverged`` with its text in ``failure`` instead of
    propagating. The episode lasts the scenario's ``duration`` (or less, when ``env``
    terminates or its ``TimeLimit`` truncates sooner).
    """
    if not (is_real(success_tolerance) and success_tolerance > 0):
        raise SpaceCaptureError(f"success_tolerance={success_tolerance!r} must be a finite number > 0 [m]")
    if not (is_real(settle_time) and settle_time >= 0):
        raise SpaceCaptureError(f"settle_time={settle_time!r} must be a finite number >= 0 [s]")
    if not callable(controller):
        raise SpaceCaptureError(f"controller={short_repr(controller, 80)} must be callable (observation -> torques)")
    base: Any = getattr(env, "unwrapped", None)
    if not hasattr(base, "action_from_torque") or getattr(base, "num_envs", None) is not None:
        raise SpaceCaptureError(
            f"env={short_repr(env, 80)} must be one SpaceCapture env (gym.make); "
            "for a vector env's rows use rollout_batch"
        )
    options = {"scenario": scenario} if scenario is not None else None
    start = time.perf_counter()
    obs, info = env.reset(options=options)
    if callable(getattr(controller, "reset", None)):  # a plain callable policy has no state
        controller.reset(base.scenario)
    dt = base.dt
    rows = [_sample(base, obs, info)]
    taus, dists, frames, refs, phases, windows = [], [], [], [], [], []
    if render:
        frames.append(env.render())
    collided = violated = diverged = False
    failure = None
    lo, hi = base.torque_bounds
    while True:
        try:
            action = _torques_of(controller(obs))
            obs, _, term, trunc, info = env.step(base.action_from_torque(action))
        except Exception as exc:
            if not catch_errors:
                raise
            failure, diverged = f"{type(exc).__name__}: {exc}", True
            break
        taus.append(np.minimum(np.maximum(action, lo), hi))  # np.clip's values, at a fraction of its cost
        diag = getattr(controller, "diagnostics", None)
        if diag is not None and "cp_op_distances" in diag:
            dists.append(np.array(diag["cp_op_distances"]))
        if diag is not None and "phase" in diag:
            refs.append(np.array(diag["x_d"]))
            phases.append(diag["phase"])
            windows.append(diag["window"])
        rows.append(_sample(base, obs, info))
        if render:
            frames.append(env.render())
        collided |= info["collided"]
        violated |= info["joint_limit_violated"]
        diverged |= info["diverged"]
        # The scenario's duration ends the episode (the env itself never truncates; a
        # TimeLimit may stop it sooner, then it is incomplete and no success).
        if term or trunc or len(taus) >= base.scenario.n_steps or (stop_on_failure and (collided or violated)):
            break
    wall = time.perf_counter() - start
    cols = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    t = cols["t"]
    tau = np.array(taus).reshape(-1, 5)
    J = effort(tau, dt)
    last = t >= t[-1] - settle_time - 1e-9
    max_last = float(np.max(cols["error"][last]))
    complete = len(t) - 1 >= base.scenario.n_steps
    ok = complete and not (collided or violated or diverged) and max_last <= success_tolerance
    return RolloutResult(
        scenario=base.scenario.name,
        controller=getattr(controller, "name", type(controller).__name__),
        t=t,
        q=cols["q"],
        qdot=cols["qdot"],
        tau=tau,
        error=cols["error"],
        error_vec=cols["error_vec"],
        ee_pos=cols["ee_pos"],
        capture_pos=cols["capture_pos"],
        target_quat=cols["target_quat"],
        clearance=cols["clearance"],
        cp_op_distances=np.array(dists) if dists else None,
        J=J,
        final_error_m=float(cols["error"][-1]),
        max_error_last_1s_m=max_last,
        min_clearance_m=float(np.min(cols["clearance"])),
        collided=bool(collided),
        joint_limit_violated=bool(violated),
        diverged=bool(diverged),
        success=bool(ok),
        wall_time_s=wall,
        failure=failure,
        frames=frames,
        captured=bool(info.get("captured", False)),
        capture_time_s=info.get("capture_time_s"),
        speed_error=cols["speed_error"],
        x_d=np.array(refs) if refs else None,
        phase=tuple(phases),
        window=tuple(windows),
        trajectory=getattr(getattr(controller, "trajectory", None), "name", "direct"),
        base=getattr(base, "base", "fixed"),
        base_pos=cols.get("base_pos"),
    )


def _sample(base, obs, info) -> dict[str, np.ndarray | float]:
    ev = obs[SLICES["capture_pos"]] - obs[SLICES["ee_pos"]]
    dv = obs[SLICES["capture_vel"]] - obs[SLICES["ee_vel"]]
    extra = {"base_pos": obs[SLICES["base_pos"]].copy()} if len(obs) > OBS_DIM else {}
    return extra | {
        "speed_error": float(np.linalg.norm(dv)),
        "t": float(base.data.time),
        "q": obs[SLICES["q"]].copy(),
        "qdot": obs[SLICES["qdot"]].copy(),
        "error": float(np.linalg.norm(ev)),
        "error_vec": ev,
        "ee_pos": obs[SLICES["ee_pos"]].copy(),
        "capture_pos": obs[SLICES["capture_pos"]].copy(),
        "target_quat": obs[SLICES["target_quat"]].copy(),
        "clearance": float(info["min_clearance"]),
    }


@dataclass(frozen=True)
class BatchResult:
    """The GA's view of N episodes run in lockstep (:func:`rollout_batch`), one entry per
    row: J as :class:`RolloutResult` computes it, the failure flags and their text."""

    J: np.ndarray  # [N^2 m^2 s], (N,)
    collided: np.ndarray  # (N,) bool
    joint_limit_violated: np.ndarray
    diverged: np.ndarray
    failure: tuple[str | None, ...]
    steps: np.ndarray  # control steps run, (N,)

    @property
    def failed(self) -> np.ndarray:
        return self.collided | self.joint_limit_violated | self.diverged


def _batched_call(controller, obs: np.ndarray) -> tuple[np.ndarray, list]:
    """Torques (N, 5) and per-row error texts from a batched controller or a list of them."""
    if isinstance(controller, (list, tuple)):
        tau = np.full((len(controller), 5), np.nan)
        errors: list[str | None] = [None] * len(controller)
        for i, (c, o) in enumerate(zip(controller, obs, strict=True)):
            try:
                tau[i] = np.asarray(c(o), dtype=np.float64)
            except Exception as exc:  # noqa: BLE001 - an episode outcome, reported per row
                errors[i] = f"{type(exc).__name__}: {exc}"
        return tau, errors
    tau = np.asarray(controller(obs), dtype=np.float64)
    return tau, list(getattr(controller, "row_errors", None) or [None] * len(obs))


def _narrowed(controller, keep: np.ndarray):
    """``controller`` for its rows ``keep``: a list's entries, or a batched controller's
    :meth:`~space_capture.controllers.CLIK.narrowed` copy."""
    if isinstance(controller, (list, tuple)):
        return [controller[i] for i in keep.tolist()]
    return controller.narrowed(keep)


def rollout_batch(venv, controller, scenarios, *, stop_on_failure: bool = True) -> BatchResult:
    """Run one episode per row of ``venv`` (a
    :class:`~space_capture.envs.vector_env.SpaceCaptureVectorEnv`; its first ``len(scenarios)``
    sub-envs) in lockstep: the same semantics as :func:`rollout` with ``catch_errors``
    (and ``stop_on_failure``), for the GA. ``controller`` is a batched controller (obs (N,
    35) -> torques (N, 5), per-row errors in ``row_errors``) or a list of N controllers.
    Rows that end stop stepping and leave the controller: a list loses their controllers, a
    batched controller with ``narrowed`` (:meth:`~space_capture.controllers.CLIK.narrowed`)
    is replaced by its copy for the rows left, so that the episodes still running pay for
    no other row (``controller`` itself keeps all its rows, and its ``row_errors`` and
    ``diagnostics`` are those of its last step, before the first row ended); any other
    batched controller keeps seeing the ended rows' last observations.
    """
    if not hasattr(venv, "reset_rows") or not isinstance(getattr(venv, "num_envs", None), int):
        raise SpaceCaptureError(f"venv={short_repr(venv, 80)} must be a SpaceCaptureVectorEnv (its rows step together)")
    n = len(scenarios)
    if not 1 <= n <= venv.num_envs:
        raise SpaceCaptureError(f"rollout_batch: {len(scenarios)} scenarios for {venv.num_envs} sub-envs")
    rows = list(range(n))
    obs = venv.reset_rows(rows, scenarios)
    envs = venv.envs[:n]
    if isinstance(controller, (list, tuple)):
        for c, e in zip(controller, envs, strict=True):
            c.reset(e.scenario)
    else:
        controller.reset([e.scenario for e in envs])
    # the applied torques of each row's steps, (n, capacity, 5), grown as the episodes run
    applied = np.empty((n, min(max(int(e.horizon) for e in envs), 1024), 5))
    steps = np.zeros(n, dtype=int)
    collided, violated, diverged = (np.zeros(n, dtype=bool) for _ in range(3))
    failure: list = [None] * n
    active = np.ones(n, dtype=bool)
    lo, hi = torque_ranges([e.model for e in envs], envs[0].idx.actuator)
    normalized = venv.envs[0].normalize_actions
    held = np.arange(n)  # the rows the controller holds, in its order
    narrowable = isinstance(controller, (list, tuple)) or hasattr(controller, "narrowed")
    while active.any():
        if narrowable and len(held) > active.sum():
            keep = np.flatnonzero(active[held])  # drop the ended rows
            controller = _narrowed(controller, keep)
            held = held[keep]
        if len(held) == n:
            tau, errors = _batched_call(controller, obs)
        else:  # the controller's rows into the batch's
            tau, errors = np.full((n, 5), np.nan), [None] * n
            tau[held], row_errors = _batched_call(controller, obs[held])
            for i, e in zip(held.tolist(), row_errors, strict=True):
                errors[i] = e
        act = np.flatnonzero(active)
        bad = ~np.isfinite(tau[act]).all(axis=1)
        if any(e is not None for e in errors):
            bad |= np.array([errors[i] is not None for i in act.tolist()])
        for i in act[bad].tolist():
            failure[i] = errors[i] or f"ControllerError: non-finite torques {short_repr(tau[i], 300)}"
            diverged[i], active[i] = True, False
        live = act[~bad]
        if not len(live):
            break
        t = np.asarray(tau, dtype=np.float64)[live].reshape(-1, 5)
        lo_live, hi_live = lo[live], hi[live]
        actions = action_of_torque(t, lo_live, hi_live) if normalized else t
        o, _, term, trunc, info = venv.step_batch(live, actions)
        at = steps[live]
        if at.max() >= applied.shape[1]:
            applied = np.concatenate([applied, np.empty_like(applied)], axis=1)
        applied[live, at] = np.minimum(np.maximum(t, lo_live), hi_live)  # np.clip's values
        steps[live] = at + 1
        obs[live] = o
        collided[live] |= info["collided"]
        violated[live] |= info["joint_limit_violated"]
        diverged[live] |= info["diverged"]
        ended = term | trunc
        if stop_on_failure:
            ended |= collided[live] | violated[live]
        active[live[ended]] = False
    J = np.array([effort(applied[i, : steps[i]], envs[i].dt) for i in rows])
    return BatchResult(J, collided, violated, diverged, tuple(failure), steps)
