"""Env steps per second: the native vector env against ``make_vec(..., "sync")``, bare
physics and the native env of an earlier revision, measured side by side in one run.

    python benchmarks/vector_env_speed.py [--num-envs 16] [--steps 200] [--repeat 3] [--baseline REV]

Every env steps the training scenario with zero torques (the physics costs the same
whatever the torques) and auto-resets at the end of an episode. The bounds are the physics
alone: ``frame_skip`` bare ``mj_step`` calls per env step on one core, and the same steps of
all N envs through one ``mujoco.rollout`` call on as many threads as the native env uses.
``--baseline`` (default: the commit before the batched episode semantics) runs that
revision's native env and single env in a fresh process, alternated with this tree's. Each
of ``--repeat`` rounds times every path back to back; the best rate of each path and the
median over the rounds of each round's ratio to sync are reported (the host's speed drifts
between rounds, so a ratio of two bests can pair a fast moment with a slow one).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import space_capture  # noqa: F401  (registers the env)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from revision import baseline_tree, run_script  # benchmarks/revision.py

#: the native vector env before the batched observation and outcome (per-row Python)
BASELINE = "2671c28"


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


def _rollout_rate(n: int, steps: int, nthread: int) -> float:
    """Env steps/s of the physics alone: n envs' ``frame_skip`` steps per call of one
    persistent ``mujoco.rollout.Rollout`` on ``nthread`` threads."""
    import mujoco.rollout

    env = gym.make("SpaceCapture-v0").unwrapped
    env.reset()
    m, d, k = env.model, env.data, env.frame_skip
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    initial = np.tile(state, (n, 1))
    control = np.zeros((n, k, m.nu))
    datas = [mujoco.MjData(m) for _ in range(max(1, nthread))]
    with mujoco.rollout.Rollout(nthread=nthread) as pool:
        start = time.perf_counter()
        for _ in range(steps):
            pool.rollout([m] * n, datas, initial, control)
        elapsed = time.perf_counter() - start
    return n * steps / elapsed


def _native_rates(n: int, steps: int, repeat: int) -> str:
    """The native env's best rate and the single env's best time per step [us], for a
    child process (``--native-only``)."""
    make = lambda: gym.make_vec("SpaceCapture-v0", num_envs=n, vectorization_mode="vector_entry_point")  # noqa: E731
    return f"{max(_rate(make, n, steps) for _ in range(repeat))} {_single_step_us(steps, SINGLE_EPISODES)}"


#: episodes each process times the single env over (an episode is 50 steps, ~20 ms)
SINGLE_EPISODES = 10


def _single_step_us(steps: int, repeat: int) -> float:
    """The single env's best time per step [us] over ``repeat`` episodes (zero torques,
    from reset)."""
    env = gym.make("SpaceCapture-v0").unwrapped
    action, best = np.zeros(5), float("inf")
    for _ in range(repeat):
        env.reset(seed=0)
        start = time.perf_counter()
        for _ in range(min(steps, env.episode_steps)):
            env.step(action)
        best = min(best, (time.perf_counter() - start) / min(steps, env.episode_steps))
    return best * 1e6


def _against_baseline(rev: str, n: int, steps: int, repeat: int) -> tuple[list[float], list[float]]:
    """``(this tree, rev)``: the native rate and the single env's time per step, each the best
    of alternated fresh processes."""
    argv = ["--native-only", "--num-envs", str(n), "--steps", str(steps), "--repeat", "1"]
    script = Path(__file__).resolve()
    new, old = [0.0, float("inf")], [0.0, float("inf")]
    with tempfile.TemporaryDirectory() as tmp:
        old_path = str(baseline_tree(rev, Path(tmp)))
        for _ in range(repeat):
            for best, path in ((old, old_path), (new, None)):
                rate, step = (float(x) for x in run_script(script, argv, path).split())
                best[0], best[1] = max(best[0], rate), min(best[1], step)
    return new, old


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", default=BASELINE, help="git revision whose native env to compare with")
    ap.add_argument("--native-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    n = a.num_envs
    if a.native_only:
        print(_native_rates(n, a.steps, a.repeat))
        return
    runs = {
        "sync": lambda: gym.make_vec("SpaceCapture-v0", num_envs=n, vectorization_mode="sync"),
        "native": lambda: gym.make_vec("SpaceCapture-v0", num_envs=n, vectorization_mode="vector_entry_point"),
        "native (1 thread)": lambda: gym.make_vec(
            "SpaceCapture-v0", num_envs=n, vectorization_mode="vector_entry_point", nthread=0
        ),
    }
    threads = min(n, os.cpu_count() or 1)  # the native env's default
    label = f"physics, rollout {threads} threads"
    rates: dict[str, list[float]] = {k: [] for k in [*runs, "physics, 1 core", label]}
    for _ in range(a.repeat):  # one round measures every path back to back
        for k, make in runs.items():
            rates[k].append(_rate(make, n, a.steps))
        rates["physics, 1 core"].append(_physics_rate(a.steps * 4))
        rates[label].append(_rollout_rate(n, a.steps, threads))
    new, old = _against_baseline(a.baseline, n, a.steps, a.repeat)
    print(f"{n} envs, {a.steps} steps each, {os.cpu_count()} cores, mujoco {mujoco.__version__}")
    # the host's speed drifts between rounds: a ratio is taken within each round, and the
    # median over the rounds reported (next to the best rate of each path)
    print(f"{'path':<28} {'env steps/s':>12} {'vs sync':>8}   (best rate; median of {a.repeat} rounds' ratios)")
    notes = {"physics, 1 core": "   (bare mj_step bound)", label: "   (the native bound)"}
    for k, v in rates.items():
        ratio = float(np.median([x / y for x, y in zip(v, rates["sync"], strict=True)]))
        print(f"{k:<28} {max(v):>12.0f} {ratio:>7.2f}x{notes.get(k, '')}")
    print(
        f"native, fresh processes: this tree {new[0]:.0f} / {a.baseline} {old[0]:.0f} env steps/s "
        f"= {new[0] / old[0]:.2f}x"
    )
    print(
        f"single env, fresh processes: this tree {new[1]:.1f} / {a.baseline} {old[1]:.1f} us per step "
        f"= {new[1] / old[1]:.2f}x the time"
    )


if __name__ == "__main__":
    main()
