"""GA training speed, measured side by side in one run.

Prints:
  * fitness evaluations (episodes) per second for the lockstep path (a backend's share of
    a generation stepped together, :func:`space_capture.rollout.rollout_batch`) and for
    the per-episode path it replaced (one single-env rollout per gene vector,
    :func:`space_capture.train.fitness.evaluate_episodes`), in process and on a 2-worker
    pool, and their ratio;
  * the physics floor: bare ``mj_step`` of the same episodes from the reset pose, shared
    by the cores, and the physics of a real training episode replayed (the states an
    evaluation visits cost more per ``mj_step``);
  * with ``--full``, the wall time of the paper's full GA (100 x 20, Table 4) on both
    paths (the whole ``Trainer.run``, and its generations alone, ``TrainResult.wall_time_s``,
    without the set-up and the outputs such as the fitness plot), each against the physics
    floor of its evaluations (estimated from one bare
    episode, and run for real: the evaluations as bare episodes on the worker processes,
    after each pair of GA runs), and that both find the same best Lambda; ``--repeat K``
    runs each path K times, alternated, and keeps the fastest of each (and the least floor run).

Usage: python benchmarks/train_speed.py [--episodes N] [--full [--repeat K]] [--workers 2]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import tempfile
import time
from unittest import mock

import gymnasium as gym
import mujoco
import numpy as np

import space_capture  # noqa: F401
from space_capture.controllers import genes as G
from space_capture.train import GASettings, PoolBackend, Trainer
from space_capture.train import ga as ga_module
from space_capture.train.backends import _worker_init
from space_capture.train.fitness import evaluate_batch, evaluate_episodes


class EpisodePool(PoolBackend):
    """The pool as it was: each worker runs its share one episode at a time."""

    evaluator = staticmethod(evaluate_episodes)


def random_lambdas(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        lam = G.LOWER + rng.random(G.N_GENES) * (G.UPPER - G.LOWER)
        lam[G.INTEGER] = np.round(lam[G.INTEGER])
        out.append(lam)
    return out


def bare_episode_seconds(scenario: str = "training") -> tuple[float, int]:
    """The least time of bare ``mj_step`` over one whole episode, and its step count."""
    env = gym.make("SpaceCapture-v0", scenario=scenario).unwrapped
    n = env.frame_skip * env.scenario.n_steps
    best = np.inf
    for _ in range(7):
        env.reset()
        t = time.perf_counter()
        mujoco.mj_step(env.model, env.data, n)
        best = min(best, time.perf_counter() - t)
    return best, n


def replayed_episode_seconds(scenario: str = "training") -> float:
    """The least time of the physics of a real episode: the paper-protocol FIS+CLIK's
    torques and the scenario's disturbance on the training scenario, recorded once and
    replayed from the initial state in one ``mujoco.rollout`` call. The arm moving near the
    target makes each ``mj_step`` dearer (the clearance sensors' distance queries) than
    from the reset pose, which :func:`bare_episode_seconds` times."""
    import mujoco.rollout

    from space_capture.controllers import make_controller
    from space_capture.envs.core import _CONTROL, _STATE

    env = gym.make("SpaceCapture-v0", scenario=scenario).unwrapped
    ctrl = make_controller("fis-clik", lambda_path="paper_protocol")
    obs, _ = env.reset()
    ctrl.reset(env.scenario)
    initial = np.empty(mujoco.mj_stateSize(env.model, _STATE))
    mujoco.mj_getState(env.model, env.data, initial, _STATE)
    controls, done = [], False
    while not done:
        tau = ctrl(obs)
        controls.append(env._lockstep.controls([0], tau[None], [env._disturbance()])[0].copy())
        obs, _, terminated, truncated, _ = env.step(tau)
        done = terminated or truncated or len(controls) >= env.episode_steps
    control = np.concatenate(controls)[None]
    data, best = mujoco.MjData(env.model), np.inf
    for _ in range(7):
        t = time.perf_counter()
        mujoco.rollout.rollout(env.model, data, initial[None], control, control_spec=_CONTROL)
        best = min(best, time.perf_counter() - t)
    return best


def _bare_episodes(count: int, scenario: str = "training") -> float:
    """Seconds of ``count`` bare episodes (reset, then the episode's ``mj_step``s) in this process."""
    env = gym.make("SpaceCapture-v0", scenario=scenario).unwrapped
    n = env.frame_skip * env.scenario.n_steps
    start = time.perf_counter()
    for _ in range(count):
        env.reset()
        mujoco.mj_step(env.model, env.data, n)
    return time.perf_counter() - start


def parallel_floor(evaluations: int, workers: int) -> float:
    """The physics floor run for real: ``evaluations`` bare episodes shared by ``workers``
    processes (started and warmed first), wall time [s]. Unlike ``evaluations x one
    episode / cores`` it pays what two busy cores cost each other and samples the host's
    speed next to the GA runs it is alternated with."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    shares = [evaluations // workers + (i < evaluations % workers) for i in range(workers)]
    # the trainer's worker set-up: Ctrl-C left to this process, and the workers die with it
    init = {"initializer": _worker_init, "initargs": (os.getpid(),)}
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), **init) as pool:
        list(pool.map(_bare_episodes, [1] * workers))  # start and import in every worker
        start = time.perf_counter()
        list(pool.map(_bare_episodes, shares))
        return time.perf_counter() - start


def _timed(fn) -> tuple[float, object]:
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def _full_ga(workers: int, episode_path: bool) -> tuple[float, object]:
    patch = (
        mock.patch.object(
            ga_module, "make_backend", lambda p, s, pen, w, d, tr, to, **kw: EpisodePool(p, s, pen, w, tr)
        )
        if episode_path
        else contextlib.nullcontext()
    )
    with tempfile.TemporaryDirectory() as out, patch:
        return _timed(lambda: Trainer(GASettings(), out, workers=workers, progress=False, video=False).run())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--full", action="store_true", help="also time the full 100 x 20 GA on both paths")
    ap.add_argument(
        "--repeat", type=int, default=1, help="full GA runs of each path, alternated; the fastest of each is kept"
    )
    args = ap.parse_args()
    lams = random_lambdas(args.episodes)
    cores = min(args.workers, os.cpu_count() or 1)
    t_bare, n_phys = bare_episode_seconds()
    t_replay = replayed_episode_seconds()
    from space_capture.controllers import fis_jit

    print(
        f"{os.cpu_count()} cores, mujoco {mujoco.__version__}, numba kernels "
        f"{'on' if fis_jit.ENABLED else 'off'}; one bare episode: {t_bare * 1e3:.2f} ms "
        f"for {n_phys} mj_step from the reset pose, {t_replay * 1e3:.2f} ms replaying a training episode"
    )

    evaluate_batch(lams[:2], "fis-clik", "training")  # warm: build the envs once
    evaluate_batch(lams, "fis-clik", "training")
    t_lock, res = _timed(lambda: evaluate_batch(lams, "fis-clik", "training"))
    t_epis, ref = _timed(lambda: evaluate_episodes(lams, "fis-clik", "training"))
    assert res == ref, "the lockstep path disagrees with the per-episode path"
    steps = sum(not r.penalised for r in res)
    print(f"{args.episodes} random-Lambda evaluations ({steps} whole episodes, the rest stopped at a violation)")
    print(
        f"in process:  lockstep {args.episodes / t_lock:6.1f} /s, per episode {args.episodes / t_epis:6.1f} /s"
        f"  (lockstep {t_epis / t_lock:.2f}x)"
    )
    with (
        PoolBackend("fis-clik", "training", 1e9, workers=args.workers) as pool,
        EpisodePool("fis-clik", "training", 1e9, workers=args.workers) as old,
    ):
        pool.map(lams), old.map(lams)  # warm the workers
        t_pool, res_pool = _timed(lambda: pool.map(lams))
        t_old, res_old = _timed(lambda: old.map(lams))
    assert res_pool == res == res_old, "backends disagree"
    print(
        f"{args.workers} workers:   lockstep {args.episodes / t_pool:6.1f} /s, per episode "
        f"{args.episodes / t_old:6.1f} /s  (lockstep {t_old / t_pool:.2f}x)"
    )

    if args.full:
        # alternated, so that a change in the host's speed meets both paths alike; the real
        # floor (the GA's evaluations as bare episodes on the workers) next to each pair
        runs, floors = [], []
        for _ in range(max(1, args.repeat)):
            runs.append((_full_ga(args.workers, False), _full_ga(args.workers, True)))
            floors.append(parallel_floor(runs[-1][0][1].evaluations, cores))
        (wall_new, new), (wall_old, old_r) = (min((r[k] for r in runs), key=lambda x: x[0]) for k in (0, 1))
        if args.repeat > 1:
            print(
                "full GA wall times [s], alternated: lockstep "
                + ", ".join(f"{r[0][0]:.1f}" for r in runs)
                + "; per episode "
                + ", ".join(f"{r[1][0]:.1f}" for r in runs)
            )
        floor, replay = (new.evaluations * t / cores for t in (t_bare, t_replay))
        run_floor = min(floors)
        print(f"full paper GA (100 x 20, {args.workers} workers), {new.evaluations} evaluations:")
        print(f"  physics floor ({cores} cores): {floor:.1f} s bare mj_step, {replay:.1f} s replayed episodes")
        print(
            f"  physics floor run on {cores} worker processes next to each GA pair: "
            + ", ".join(f"{f:.1f}" for f in floors)
            + " s"
        )
        for label, wall, r in (("lockstep:   ", wall_new, new), ("per episode:", wall_old, old_r)):
            print(
                f"  {label}  {wall:.1f} s = {wall / floor:.2f}x the floor ({wall / replay:.2f}x the replayed, "
                f"{wall / run_floor:.2f}x the floor run), best J = {r.best_J:.4f}"
            )
            ga = r.wall_time_s  # the generations alone: the run less the trainer's set-up and outputs
            print(
                f"  {'':12}  of which the generations {ga:.1f} s = {ga / floor:.2f}x the floor "
                f"({ga / run_floor:.2f}x the floor run); set-up and outputs (best.json, history, fitness plot) "
                f"{wall - ga:.1f} s"
            )
        print(
            f"  lockstep is {wall_old / wall_new:.2f}x faster ({old_r.wall_time_s / new.wall_time_s:.2f}x over the "
            f"generations); same best Lambda: {np.array_equal(new.best_genes, old_r.best_genes)}"
        )


if __name__ == "__main__":
    main()
