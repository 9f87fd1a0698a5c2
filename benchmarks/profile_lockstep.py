"""Where a lockstep GA evaluation spends its time: cProfile shares of one worker's chunk.

Evaluates ``--batches`` chunks of ``--rows`` random-Lambda FIS+CLIK episodes on the
training scenario (as one GA worker evaluates its share of a generation,
:func:`space_capture.train.fitness.evaluate_batch`) under cProfile and prints the share of
the total time spent in the physics (``mujoco.rollout``), the controller (and, within it,
the own model's kinematics and inverse dynamics, the FIS weights and the compiled or numpy
control law), and the env's work around the physics. With numba the own model's
kinematics and dynamics are the compiled chain kernels (``controllers/chain_jit.py``), else
MuJoCo's calls row by row; with numba these fixed-base, direct-trajectory rows run all the
kernels from the one-call step (``controllers/step_jit.py``), and the lines of the kernels
called one by one then read 0. cProfile's own cost inflates the Python parts, so the shares
bound what compiling them could save; they are not timings.

Usage: python benchmarks/profile_lockstep.py [--rows 9] [--batches 10]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_speed import random_lambdas  # benchmarks/train_speed.py

from space_capture.controllers import fis_jit
from space_capture.train.fitness import evaluate_batch

#: (label, file suffix, function name) of the profiled parts, by cumulative time
PARTS = (
    ("physics (mujoco.rollout)", "~", "<built-in method mujoco._rollout.rollout>"),
    ("controller call", "controllers/clik.py", "__call__"),
    ("  the one-call step, compiled (step_jit.step)", "controllers/step_jit.py", "step"),
    ("  kinematics, H and C qdot (RowModels.states)", "controllers/kinematics.py", "states"),
    ("  link 2 at q +- h qdot (RowModels.link2_frames)", "controllers/kinematics.py", "link2_frames"),
    ("  inverse dynamics (RowModels.inverse_dynamics)", "controllers/kinematics.py", "inverse_dynamics"),
    ("  FIS weights (FISCLIK.weights)", "controllers/fis_clik.py", "weights"),
    ("  control law, compiled (clik_jit.law)", "controllers/clik_jit.py", "law"),
    ("  CP-OP geometry, compiled (clik_jit.proximity)", "controllers/clik_jit.py", "proximity"),
    ("env step of the rows (step_batch)", "envs/vector_env.py", "step_batch"),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=9, help="episodes per chunk (a worker's share of a generation)")
    ap.add_argument("--batches", type=int, default=10)
    args = ap.parse_args()
    lams = random_lambdas(args.rows * (args.batches + 1), seed=1)
    evaluate_batch(lams[: args.rows], "fis-clik", "training")  # warm: the env, the kernels
    prof = cProfile.Profile()
    prof.enable()
    for b in range(1, args.batches + 1):
        evaluate_batch(lams[b * args.rows : (b + 1) * args.rows], "fis-clik", "training")
    prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]  # {(file, line, name): (cc, nc, tt, ct, callers)}
    total = sum(tt for _, _, tt, _, _ in stats.values())
    print(
        f"{args.batches} chunks of {args.rows} FIS+CLIK episodes (training scenario), numba kernels "
        f"{'on' if fis_jit.ENABLED else 'off'}; {total:.2f} s under cProfile"
    )
    for label, suffix, name in PARTS:
        cum = sum(ct for (f, _, n), (_, _, _, ct, _) in stats.items() if f.endswith(suffix) and n == name)
        print(f"  {label:<52} {100 * cum / total:5.1f} %")
    physics = next(ct for (f, _, n), (_, _, _, ct, _) in stats.items() if n == PARTS[0][2])
    step = sum(
        ct for (f, _, n), (_, _, _, ct, _) in stats.items() if f.endswith("envs/vector_env.py") and n == "step_batch"
    )
    print(f"  {'  the env around the physics (step_batch less it)':<52} {100 * (step - physics) / total:5.1f} %")


if __name__ == "__main__":
    main()
