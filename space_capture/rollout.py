"""Episode roll-outs and their metrics, all in one place (eq. 34 and the success test)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from space_capture.envs.observation import SLICES
from space_capture.errors import SpaceCaptureError

#: Keys of :meth:`RolloutResult.summary` -- the ``bench --json`` contract.
SUMMARY_KEYS = (
    "scenario", "controller", "J", "final_error_m", "max_error_last_1s_m", "min_clearance_m",
    "collided", "joint_limit_violated", "diverged", "success", "wall_time_s", "captured",
    "capture_time_s", "trajectory",
)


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

    def summary(self) -> dict[str, Any]:
        """The metrics under the ``bench --json`` contract keys (JSON-serialisable)."""
        return {
            "scenario": self.scenario, "controller": self.controller, "J": float(self.J),
            "final_error_m": float(self.final_error_m),
            "max_error_last_1s_m": float(self.max_error_last_1s_m),
            "min_clearance_m": float(self.min_clearance_m), "collided": bool(self.collided),
            "joint_limit_violated": bool(self.joint_limit_violated),
            "diverged": bool(self.diverged), "success": bool(self.success),
            "wall_time_s": float(self.wall_time_s), "captured": bool(self.captured),
            "capture_time_s": None if self.capture_time_s is None else float(self.capture_time_s),
            "trajectory": self.trajectory,
        }

    @property
    def failed(self) -> bool:
        """A joint-limit violation, a collision, divergence or a controller failure."""
        return self.collided or self.joint_limit_violated or self.diverged or self.failure is not None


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

    ``success`` means the end-effector stayed within ``success_tolerance`` [m] of the
    capture point at every sample of the last ``settle_time`` [s], with no joint-limit
    violation, no collision and no divergence. With ``stop_on_failure`` the episode stops
    at the first violation (the GA does this: the penalty is already certain). With
    ``catch_errors`` an exception from the controller ends the episode as ``diverged``
    with its text in ``failure`` instead of propagating. The episode lasts the scenario's
    ``duration`` (or less, when ``env`` terminates or its ``TimeLimit`` truncates sooner).
    """
    if not (np.isfinite(success_tolerance) and success_tolerance > 0):
        raise SpaceCaptureError(f"success_tolerance={success_tolerance!r} must be > 0")
    base = env.unwrapped
    options = {"scenario": scenario} if scenario is not None else None
    start = time.perf_counter()
    obs, info = env.reset(options=options)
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
            action = np.asarray(controller(obs), dtype=np.float64)  # torques [N m]
            obs, _, term, trunc, info = env.step(base.action_from_torque(action))
        except Exception as exc:  # noqa: BLE001 - reported, optionally re-raised
            if not catch_errors:
                raise
            failure, diverged = f"{type(exc).__name__}: {exc}", True
            break
        taus.append(np.clip(action, lo, hi))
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
    J = float(np.sum(tau * tau) * dt)
    last = t >= t[-1] - settle_time - 1e-9
    max_last = float(np.max(cols["error"][last]))
    complete = len(t) - 1 >= base.scenario.n_steps
    ok = complete and not (collided or violated or diverged) and max_last <= success_tolerance
    return RolloutResult(
        scenario=base.scenario.name, controller=getattr(controller, "name", type(controller).__name__),
        t=t, q=cols["q"], qdot=cols["qdot"], tau=tau, error=cols["error"],
        error_vec=cols["error_vec"], ee_pos=cols["ee_pos"], capture_pos=cols["capture_pos"],
        target_quat=cols["target_quat"], clearance=cols["clearance"],
        cp_op_distances=np.array(dists) if dists else None, J=J,
        final_error_m=float(cols["error"][-1]), max_error_last_1s_m=max_last,
        min_clearance_m=float(np.min(cols["clearance"])), collided=bool(collided),
        joint_limit_violated=bool(violated), diverged=bool(diverged), success=bool(ok),
        wall_time_s=wall, failure=failure, frames=frames,
        captured=bool(info.get("captured", False)), capture_time_s=info.get("capture_time_s"),
        speed_error=cols["speed_error"], x_d=np.array(refs) if refs else None,
        phase=tuple(phases), window=tuple(windows),
        trajectory=getattr(getattr(controller, "trajectory", None), "name", "direct"),
    )


def _sample(base, obs, info) -> dict[str, np.ndarray | float]:
    ev = obs[SLICES["capture_pos"]] - obs[SLICES["ee_pos"]]
    dv = obs[SLICES["capture_vel"]] - obs[SLICES["ee_vel"]]
    return {"speed_error": float(np.linalg.norm(dv)),
        "t": float(base.data.time), "q": obs[SLICES["q"]].copy(),
        "qdot": obs[SLICES["qdot"]].copy(), "error": float(np.linalg.norm(ev)), "error_vec": ev,
        "ee_pos": obs[SLICES["ee_pos"]].copy(), "capture_pos": obs[SLICES["capture_pos"]].copy(),
        "target_quat": obs[SLICES["target_quat"]].copy(), "clearance": float(info["min_clearance"]),
    }
