"""Env steps per second: the native vector env against ``make_vec(..., "sync")`` and bare
``mj_step`` physics, measured side by side in one run.

    python benchmarks/vector_env_speed.py [--num-envs 16] [--steps 200] [--repeat 3]

Every env steps the training scenario with zero torques (the physics costs the same
whatever the torques) and auto-resets at the end of an episode. "physics" is the bound:
``frame_skip`` bare ``mj_step`` calls per env step, on one core. The best of ``--repeat``
runs is reported for each.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import mujoco
import numpy as np

import space_capture  # noqa: F401  (registers the env)


def _rate(make, n: int, steps: int) -> float:
    env = make()
    env.reset(seed=0)
    actions = np.zeros((n, 5), dtype=np.float32)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    elapsed = time.perf_counter() - start
    env.close()
    return n * steps / elapsed


def _physics_rate(steps: int) -> float:
    env = gym.make("SpaceCapture-v0").unwrapped
    env.reset()
    m, d, k = env.model, env.data, env.frame_skip
    start = time.perf_counter()
    for _ in range(steps):
        for _ in range(k):
            mujoco.mj_step(m, d)
    return steps / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    n = a.num_envs
    runs = {
        "sync": lambda: gym.make_vec("SpaceCapture-v0", num_envs=n, vectorization_mode="sync"),
        "native": lambda: gym.make_vec("SpaceCapture-v0", num_envs=n, vectorization_mode="vector_entry_point"),
        "native (1 thread)": lambda: gym.make_vec(
            "SpaceCapture-v0", num_envs=n, vectorization_mode="vector_entry_point", nthread=0
        ),
    }
    best = {k: 0.0 for k in runs}
    phys = 0.0
    for _ in range(a.repeat):
        for k, make in runs.items():
            best[k] = max(best[k], _rate(make, n, a.steps))
        phys = max(phys, _physics_rate(a.steps * 4))
    print(f"{n} envs, {a.steps} steps each, {os.cpu_count()} cores, mujoco {mujoco.__version__}")
    print(f"{'path':<20} {'env steps/s':>12} {'vs sync':>8}")
    for k, v in best.items():
        print(f"{k:<20} {v:>12.0f} {v / best['sync']:>7.2f}x")
    print(f"{'physics, 1 core':<20} {phys:>12.0f} {phys / best['sync']:>7.2f}x   (bare mj_step bound)")


if __name__ == "__main__":
    main()
