"""Where one lockstep control step of a GA worker's chunk spends its time, in microseconds.

A worker's chunk (:func:`space_capture.train.fitness.evaluate_batch` of ``--rows`` random
Λ on the training scenario) runs 50 control steps; each steps every row's physics through
``mujoco.rollout`` and runs the env's and the controller's Python and compiled kernels
around it. This script wraps the parts of that step in ``time.perf_counter`` (about a
microsecond each, against cProfile's tens, ``benchmarks/profile_lockstep.py``), evaluates
``--batches`` chunks and prints each part's time per control step, nested as the calls
are. Below them, for comparison, the same rows' physics alone: the rollout call of one
control interval repeated back to back, as warm as it gets, and as many bare ``mj_step``.
What the rollout costs inside the chunk above that is the price of the Python between
its calls (the caches it leaves cold), not work the chunk could drop.

Usage: python benchmarks/step_budget.py [--rows 9] [--batches 40]
"""

from __future__ import annotations

import argparse
import sys
import time
import timeit
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_speed import random_lambdas  # benchmarks/train_speed.py

import space_capture.rollout as rollout_module
from space_capture.controllers import fis_jit, kinematics, step_jit
from space_capture.envs import core, core_jit, vector_env
from space_capture.train import fitness


class Timers:
    """Accumulated seconds per label of the wrapped functions."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, owner, name: str, label: str) -> None:
        f = getattr(owner, name)
        seconds = self.seconds

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                seconds[label] = seconds.get(label, 0.0) + time.perf_counter() - start
                calls[label] = calls.get(label, 0) + 1

        calls = self.calls
        setattr(owner, name, timed)


class _TimedRollout:
    """A lockstep's persistent rollout whose calls are timed."""

    def __init__(self, pool, timers: Timers):
        self.pool, self.timers = pool, timers

    def rollout(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self.pool.rollout(*args, **kwargs)
        finally:
            s = self.timers.seconds
            s[PHYSICS] = s.get(PHYSICS, 0.0) + time.perf_counter() - start

    def close(self):
        self.pool.close()


PHYSICS = "      physics (mujoco.rollout)"
CHECKS = "      interval checks (compiled)"
CONTROLLER = "  controller call"
#: (owner, function, label), the labels' indentation nesting them as the calls nest
PARTS = (
    (rollout_module, "rollout_batch", "chunk's episodes (rollout_batch)"),
    (rollout_module, "_batched_call", CONTROLLER),
    (step_jit, "step", "    its compiled step (step_jit.step, with numba)"),
    (kinematics.RowModels, "inverse_dynamics", "    its inverse dynamics (H qdd + C qdot)"),
    (vector_env.SpaceCaptureVectorEnv, "step_batch", "  env step of the rows (step_batch)"),
    (vector_env.SpaceCaptureVectorEnv, "_torques", "    the torques checked"),
    (core.Lockstep, "advance", "    physics interval (Lockstep.advance)"),
    (core.Lockstep, "controls", "      its controls and disturbance"),
    (core.Lockstep, "_write_back", "      end state written back and forwarded"),
    (core.Lockstep, "observe", "    observation (Lockstep.observe)"),
    (core, "outcome_rows", "    outcome: J, reward, capture (outcome_rows)"),
    (vector_env.SpaceCaptureVectorEnv, "reset_rows", "  resets, per step"),
)
#: MuJoCo's per-row calls around the rollout
MUJOCO_CALLS = ("mj_getState", "mj_setState", "mj_forward", "mj_jacSite")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=9, help="episodes per chunk (a worker's share of a generation)")
    ap.add_argument("--batches", type=int, default=40)
    args = ap.parse_args()
    lams = random_lambdas(args.rows * (args.batches + 1), seed=1)
    fitness.evaluate_batch(lams[: args.rows], "fis-clik", "training")  # warm: the env, the kernels
    (_, venv, _, scenario), *_ = fitness._CACHE.values()
    timers = Timers()
    for owner, name, label in PARTS:
        timers.wrap(owner, name, label)
    for name in MUJOCO_CALLS:
        timers.wrap(mujoco, name, f"  MuJoCo's {name}, every call")
    if core_jit.ENABLED:
        timers.wrap(core_jit, "interval", CHECKS)
    venv.lockstep._pool = _TimedRollout(venv.lockstep._pool, timers)
    start = time.perf_counter()
    for b in range(1, args.batches + 1):
        fitness.evaluate_batch(lams[b * args.rows : (b + 1) * args.rows], "fis-clik", "training")
    total = time.perf_counter() - start
    steps = timers.calls[CONTROLLER]  # one controller call per control step
    print(
        f"{args.batches} chunks of {args.rows} FIS+CLIK episodes (training scenario), numba kernels "
        f"{'on' if fis_jit.ENABLED else 'off'}: {steps} control steps, {1e6 * total / steps:.0f} us each"
    )
    labels = [label for _, _, label in PARTS]
    labels.insert(labels.index("      its controls and disturbance"), PHYSICS)
    if core_jit.ENABLED:
        labels.insert(labels.index("      end state written back and forwarded"), CHECKS)
    labels += [f"  MuJoCo's {name}, every call" for name in MUJOCO_CALLS]
    for label in labels:
        seconds = timers.seconds.get(label, 0.0)
        print(f"  {label:<52} {1e6 * seconds / steps:7.1f} us  {100 * seconds / total:5.1f} %")
    _physics_alone(venv, scenario, args.rows)


def _physics_alone(venv, scenario, rows: int) -> None:
    """The rows' physics of one control interval, back to back: the rollout call and bare
    ``mj_step`` (from the reset states)."""
    venv.lockstep._pool = venv.lockstep._pool.pool
    venv.reset_rows(list(range(rows)), [scenario] * rows)
    ls = venv.lockstep
    rs = ls._rowset(list(range(rows)))
    state0 = ls._state0[:rows]
    for m, d, s in zip(rs.models, rs.datas, state0, strict=True):
        mujoco.mj_getState(m, d, s, core._STATE)
    control = np.zeros_like(ls._control[:rows])
    states, sensors = ls._states[:rows], ls._sensor[:rows]

    def rollout() -> None:
        ls._pool.rollout(rs.models, ls._scratch, state0, control, state=states, sensordata=sensors, **ls._rollout_args)

    model, data = rs.models[0], mujoco.MjData(rs.models[0])

    def bare() -> None:
        for _ in range(rows):
            mujoco.mj_setState(model, data, state0[0], core._STATE)
            for _ in range(ls.frame_skip):
                mujoco.mj_step(model, data)

    n = 300
    for label, f in (("one interval's rollout, back to back", rollout), ("as many bare mj_step", bare)):
        f()
        print(f"  {label:<52} {1e6 * min(timeit.repeat(f, number=n, repeat=3)) / n:7.1f} us")


if __name__ == "__main__":
    main()
