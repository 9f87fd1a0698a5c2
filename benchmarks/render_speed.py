"""Frame time of ``rgb_array`` rendering: SpaceCapture-v0 (fast and high quality) against
Gymnasium's Reacher-v5, in the same run and at the same size.

The three envs render in turn, one frame each per round after ``--warmup`` untimed
rounds, so that a change of the machine's load hits all of them alike; the median frame
time per env and its ratio to Reacher-v5 are printed (issue 9's goal: the default, fast
quality at most 4x Reacher-v5).

Usage: python benchmarks/render_speed.py [--width 640] [--height 480] [--frames 40]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import space_capture  # noqa: F401  (registers the env; MUJOCO_GL=egl when headless)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=3)
    args = ap.parse_args()
    size = dict(render_mode="rgb_array", width=args.width, height=args.height)
    envs = {
        "Reacher-v5": gym.make("Reacher-v5", **size),
        "SpaceCapture-v0 fast (default)": gym.make("SpaceCapture-v0", render_quality="fast", **size),
        "SpaceCapture-v0 high (render CLI)": gym.make("SpaceCapture-v0", render_quality="high", **size),
    }
    times: dict[str, list[float]] = {name: [] for name in envs}
    for env in envs.values():
        env.reset(seed=0)
    for k in range(args.warmup + args.frames):
        for name, env in envs.items():
            _, _, term, trunc, _ = env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
            if term or trunc:
                env.reset(seed=0)
            t0 = time.perf_counter()
            env.render()
            if k >= args.warmup:
                times[name].append(time.perf_counter() - t0)
    for env in envs.values():
        env.close()
    ref = float(np.median(times["Reacher-v5"]))
    print(f"{args.width}x{args.height} rgb_array, median of {args.frames} interleaved frames per env")
    for name, t in times.items():
        med = float(np.median(t))
        print(f"{name:<34} {1e3 * med:6.1f} ms per frame = {med / ref:5.2f} x Reacher-v5")


if __name__ == "__main__":
    main()
