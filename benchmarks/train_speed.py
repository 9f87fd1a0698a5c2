"""GA training speed, measured side by side in one run.

Prints:
  * fitness evaluations (episodes) per second, serial against a 2-worker pool, and the
    scaling ratio;
  * the cost of one evaluation as a ratio to bare MuJoCo stepping of the same episode;
  * where the time of an evaluation goes (cProfile, top functions);
  * with ``--full``, the wall time of the paper's full GA (20 x 100, Table 4).

Usage: python benchmarks/train_speed.py [--episodes N] [--full]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import tempfile
import time

import mujoco
import numpy as np

import space_capture  # noqa: F401
from space_capture.controllers import genes as G
from space_capture.train import GASettings, PoolBackend, SerialBackend, Trainer


def random_lambdas(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        lam = G.LOWER + rng.random(G.N_GENES) * (G.UPPER - G.LOWER)
        lam[G.INTEGER] = np.round(lam[G.INTEGER])
        out.append(lam)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--full", action="store_true", help="also time the full 20 x 100 GA")
    args = ap.parse_args()
    lams = random_lambdas(args.episodes)

    serial = SerialBackend("fis-clik", "training", 1e9)
    serial.map(lams[:2])  # warm: build the env and the controller once
    t = time.perf_counter()
    res = serial.map(lams)
    t_serial = time.perf_counter() - t
    full_episodes = sum(not r.penalised for r in res)

    with PoolBackend("fis-clik", "training", 1e9, workers=2) as pool:
        pool.map(lams[:4])  # warm both workers
        t = time.perf_counter()
        res_pool = pool.map(lams)
        t_pool = time.perf_counter() - t
    assert [r.J for r in res] == [r.J for r in res_pool], "backends disagree"
    print(f"{args.episodes} random-Lambda evaluations: {full_episodes} ran the whole episode, "
          f"{args.episodes - full_episodes} stopped early at a violation")
    print(f"serial:    {args.episodes / t_serial:6.1f} episodes/s")
    print(f"2 workers: {args.episodes / t_pool:6.1f} episodes/s  (scaling {t_serial / t_pool:.2f} x)")

    import gymnasium as gym
    env = gym.make("SpaceCapture-v0", scenario="training").unwrapped
    n_phys = env.frame_skip * env.scenario.n_steps

    def bare():
        env.reset()
        mujoco.mj_step(env.model, env.data, n_phys)

    t_bare = min(_timed(bare) for _ in range(7))
    good = [lam for lam, r in zip(lams, res) if not r.penalised][:10] or lams[:10]
    t_eval = min(_timed(lambda: serial.map(good)) for _ in range(3)) / len(good)
    print(f"one complete evaluation: {t_eval * 1e3:.1f} ms = {t_eval / t_bare:.1f} x bare MuJoCo "
          f"stepping of the same episode ({t_bare * 1e3:.2f} ms for {n_phys} mj_step)")

    # coarse split of one evaluation: controller calls against the env's step (physics + checks)
    from space_capture.controllers import FISCLIK
    from space_capture.rollout import rollout

    class Timed:
        name = "timed"

        def __init__(self, inner):
            self.inner, self.spent = inner, 0.0

        def reset(self, scenario=None):
            self.inner.reset(scenario)

        def __call__(self, obs):
            t0 = time.perf_counter()
            out = self.inner(obs)
            self.spent += time.perf_counter() - t0
            return out

    timed = Timed(FISCLIK(good[0]))
    genv = gym.make("SpaceCapture-v0", scenario="training")
    t0 = time.perf_counter()
    for _ in range(5):
        rollout(genv, timed)
    total = time.perf_counter() - t0
    print(f"split of an evaluation: controller {100 * timed.spent / total:.0f} %, env step "
          f"{100 * (total - timed.spent) / total:.0f} % (of which bare mj_step "
          f"{100 * 5 * t_bare / total:.0f} %)")

    prof = cProfile.Profile()
    prof.enable()
    serial.map(good)
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
    print("where an evaluation's time goes (cProfile, by own time):")
    print("\n".join(line for line in buf.getvalue().splitlines()[6:] if line.strip()))

    if args.full:
        with tempfile.TemporaryDirectory() as out:
            t = time.perf_counter()
            result = Trainer(GASettings(), out, workers=2, progress=False, video=False).run()
            wall = time.perf_counter() - t
        print(f"full paper GA (20 x 100, 2 workers): {wall:.1f} s, {result.evaluations} evaluations, "
              f"best J = {result.best_J:.4f}")


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
