"""Controller speed, measured side by side in one run.

Prints:
  * the cost of one control step of CLIK and FIS+CLIK (the controller call alone) as a
    ratio to bare ``mj_step`` for the same simulated time (one control interval);
  * a whole 5 s FIS+CLIK episode of the training scenario (env + controller) as a ratio to
    the bare physics of that episode (``mj_step`` for the same number of physics steps);
  * a predictive-trajectory episode against a direct one (the paper's reference);
  * the vectorised FIS against scikit-fuzzy's ``ControlSystemSimulation`` on the same inputs;
  * the batched controllers: the amortised cost of one episode in a batch of N = 20
    (FIS+CLIK with a Lambda per row, as a GA population, and CLIK: the N-row controller
    over the episode's observations, divided by N, plus the bare physics of one episode)
    as a ratio to bare physics, and the same 20 rows by 20 single calls;
  * a single episode (env + controller, as above, and the env alone with zero torques)
    against the single path of a baseline revision (default: main just before the batched
    controllers were merged, so the env is the same), each in a fresh process on a copy of
    that revision, alternated so that both see the same load, and this tree with numba
    turned off (``SPACE_CAPTURE_NUMBA=0``): the best time of each and the median over
    ``--rounds`` rounds of each round's ratio.

The numba lines appear where numba is installed (``pip install -e ".[numba]"``): the
compiled control law and FIS (controllers.clik_jit, controllers.fis_jit) beside the numpy
path. Their warm-up, the first control step of a process, is reported on its own.

Usage: python benchmarks/controller_speed.py [--repeat N] [--rounds N] [--baseline REV]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import space_capture  # noqa: F401
from space_capture.controllers import CLIK, FISCLIK, default_lambda, make_controller, systems_from_lambda, to_skfuzzy
from space_capture.rollout import rollout

sys.path.insert(0, str(Path(__file__).resolve().parent))
from revision import baseline_tree, run_script  # benchmarks/revision.py


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


#: main just before the batched controllers were merged (the single path, the same env)
BASELINE = "8bcdb5f"
BATCH = 20


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--baseline", default=BASELINE, help="git revision of the single path to compare with")
    ap.add_argument("--rounds", type=int, default=5, help="alternated fresh-process rounds of the single episodes")
    ap.add_argument("--single-episode", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat={args.repeat} must be >= 1")
    if args.rounds < 1:
        ap.error(f"--rounds={args.rounds} must be >= 1")
    if args.single_episode:  # child mode: one line of episode times [ms]
        gym_env = gym.make("SpaceCapture-v0", scenario="training")
        times = [best_of(lambda c=c: rollout(gym_env, c), args.repeat) for c in (_ZeroCached(), CLIK(), FISCLIK())]
        print(" ".join(f"{t * 1e3:.4f}" for t in times))
        return

    warm_up = jit_warm_up()
    env = gym.make("SpaceCapture-v0", scenario="training").unwrapped
    m, d = env.model, env.data
    n_phys = env.frame_skip * env.scenario.n_steps

    def bare_episode():
        env.reset()
        mujoco.mj_step(m, d, n_phys)

    t_bare = best_of(bare_episode, args.repeat)
    t_bare_step = t_bare / env.scenario.n_steps

    obs, _ = env.reset()
    for _ in range(10):
        obs, *_ = env.step(np.zeros(5))
    print(
        f"bare physics: {t_bare * 1e3:.2f} ms per 5 s episode ({n_phys} mj_step, "
        f"{t_bare_step * 1e6:.0f} us per 0.1 s control interval)"
    )
    from space_capture.controllers import fis_jit

    jit = fis_jit.ENABLED
    ctrls = (CLIK(), FISCLIK())
    step = {(c.name, on): float("inf") for c in ctrls for on in (True, False)}
    for _ in range(args.repeat):  # the controllers and paths interleaved: the host's drift hits them alike
        for ctrl in ctrls:
            for on in (True, False) if jit else (False,):
                _numba(on)
                t = best_of(lambda ctrl=ctrl: [ctrl(obs) for _ in range(50)], 1) / 50
                step[ctrl.name, on] = min(step[ctrl.name, on], t)
    _numba(jit)
    for ctrl in ctrls:
        t = step[ctrl.name, jit]
        plain = ""
        if jit:  # the numpy path beside it
            t_np = step[ctrl.name, False]
            plain = f" (numpy path {t_np * 1e6:.0f} us: numba {t_np / t:.2f} x faster)"
        print(
            f"{ctrl.name:>9} control step: {t * 1e6:7.0f} us = {t / t_bare_step:5.2f} x bare "
            f"mj_step over the same 0.1 s{plain}"
        )

    gym_env = gym.make("SpaceCapture-v0", scenario="training")
    for ctrl in (CLIK(), FISCLIK()):
        t = best_of(lambda ctrl=ctrl: rollout(gym_env, ctrl), args.repeat)
        print(
            f"{ctrl.name:>9} episode (env + controller): {t * 1e3:6.1f} ms = "
            f"{t / t_bare:5.2f} x bare physics of the episode"
        )
    for name in ("clik", "fis-clik"):  # the capture planner against the paper's reference
        direct, planned = (make_controller(name, trajectory=tr) for tr in ("direct", "predictive"))
        t_d = t_p = float("inf")
        for _ in range(args.repeat):  # interleaved, so that both see the same machine load
            t_d = min(t_d, best_of(lambda direct=direct: rollout(gym_env, direct), 1))
            t_p = min(t_p, best_of(lambda planned=planned: rollout(gym_env, planned), 1))
        print(
            f"{name:>9} episode, predictive / direct trajectory: {t_p * 1e3:6.1f} / {t_d * 1e3:6.1f} ms "
            f"= {t_p / t_d:4.2f} x"
        )
    t_env = best_of(lambda: rollout(gym_env, _ZeroCached()), args.repeat)
    print(f"     zero episode (env alone):        {t_env * 1e3:6.1f} ms = {t_env / t_bare:5.2f} x bare physics")

    lam = default_lambda()
    fis1, _ = systems_from_lambda(lam)
    from skfuzzy import control as ctrl_mod

    # cache=False: scikit-fuzzy would otherwise memoise repeated inputs
    sim = ctrl_mod.ControlSystemSimulation(to_skfuzzy(lam)[0], cache=False)
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.5, 1.5, (40, 5, 2))

    def sk():
        for a, b in x.reshape(-1, 2):
            sim.input["angle"], sim.input["rate"] = a, b
            sim.compute()

    a1, a2 = np.ascontiguousarray(x[..., 0]), np.ascontiguousarray(x[..., 1])
    t_sk = best_of(sk, args.repeat) / x[..., 0].size
    jit, fis_jit.ENABLED = fis_jit.ENABLED, False
    t_np = best_of(lambda: [fis1(u, v) for u, v in zip(a1, a2, strict=True)], args.repeat) / a1.size
    fis_jit.ENABLED = jit
    print(
        f"FIS1 per evaluation: scikit-fuzzy {t_sk * 1e6:.0f} us, vectorised numpy (5 inputs "
        f"per call) {t_np * 1e6:.1f} us: speed-up {t_sk / t_np:.0f} x"
    )
    if jit:
        t_jit = best_of(lambda: [fis1(u, v) for u, v in zip(a1, a2, strict=True)], args.repeat) / a1.size
        print(
            f"FIS1 per evaluation, numba kernel (5 inputs per call): {t_jit * 1e6:.2f} us = "
            f"{t_np / t_jit:.0f} x the numpy path"
        )

    print(warm_up)
    batched(env, t_bare, args.repeat)
    single_against_baseline(args.baseline, args.repeat, args.rounds)


def jit_warm_up() -> str:
    """The first FIS+CLIK control step of the process (numba compiles its kernels there, or
    loads them from its on-disk cache) against the next ones."""
    from space_capture.controllers import fis_jit

    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset()
    ctrl = FISCLIK()
    t0 = time.perf_counter()
    ctrl(obs)
    first = time.perf_counter() - t0
    then = best_of(lambda: ctrl(obs), 20)
    if not fis_jit.ENABLED:
        return "numba: not installed or SPACE_CAPTURE_NUMBA=0; the control law and the FIS run on numpy"
    return (
        f"numba: the first FIS+CLIK step of this process took {first:.2f} s (the kernels compiled, or "
        f"loaded from numba's cache); then {then * 1e6:.0f} us a step"
    )


def _numba(on: bool) -> None:
    """Both kernels (the FIS and the control law) on or off, where numba is installed."""
    from space_capture.controllers import clik_jit, fis_jit

    fis_jit.ENABLED = clik_jit.ENABLED = on and fis_jit.numba is not None


def record_batch(ctrl, scenario, n: int) -> np.ndarray:
    """The observations (steps, n, 35) of n lockstep episodes of ``scenario`` under the
    n-row controller ``ctrl`` (a row that ends keeps its last observation)."""
    envs = [gym.make("SpaceCapture-v0", scenario=scenario).unwrapped for _ in range(n)]
    obs = np.array([e.reset()[0] for e in envs])
    ctrl.reset([scenario] * n)
    alive, out = np.ones(n, bool), []
    for _ in range(scenario.n_steps):
        out.append(obs.copy())
        tau = ctrl(obs)
        for i in np.flatnonzero(alive):
            o, _, term, trunc, _ = envs[i].step(tau[i])
            obs[i] = o
            alive[i] = not (term or trunc)
    return np.array(out)


def batched(env, t_bare: float, repeat: int) -> None:
    """Amortised episode cost at N = BATCH against bare physics, and against single calls."""
    from space_capture.controllers import genes as G

    rng = np.random.default_rng(0)
    lams = G.LOWER + rng.random((BATCH, G.N_GENES)) * (G.UPPER - G.LOWER)
    lams[:, G.INTEGER] = np.round(lams[:, G.INTEGER])
    from space_capture.controllers import fis_jit

    scenario = env.scenario
    jit = fis_jit.ENABLED
    cases = [(name, on) for name in ("fis-clik", "clik") for on in ((True, False) if jit else (False,))]
    for name, use_jit in cases:
        _numba(use_jit)
        if name == "fis-clik":
            batch, singles = FISCLIK(lams), [FISCLIK(lam) for lam in lams]
        else:
            batch, singles = CLIK(), [CLIK() for _ in range(BATCH)]
        obs = record_batch(batch, scenario, BATCH)

        def run_batch(batch=batch, obs=obs):
            batch.reset([scenario] * BATCH)
            for o in obs:
                batch(o)

        def run_singles(singles=singles, obs=obs):
            for c in singles:
                c.reset(scenario)
            for o in obs:
                for c, row in zip(singles, o, strict=True):
                    c(row)

        t_b = t_s = float("inf")
        for _ in range(repeat):  # interleaved, so that both see the same machine load
            t_b = min(t_b, best_of(run_batch, 1))
            t_s = min(t_s, best_of(run_singles, 1))
        steps = len(obs) * BATCH
        amortised = t_b / BATCH + t_bare
        _numba(jit)
        label = f"{name} ({'numba' if use_jit else 'numpy'})"
        print(
            f"{label:>20} batched N = {BATCH}: {t_b / steps * 1e6:6.1f} us per row and control step "
            f"({t_s / steps * 1e6:6.1f} us as {BATCH} single calls: {t_s / t_b:4.1f} x); "
            f"amortised episode (controller / {BATCH} + bare physics) {amortised * 1e3:5.2f} ms = "
            f"{amortised / t_bare:4.2f} x bare physics"
        )


def _child(script: Path, pythonpath: str | None, repeat: int, numba: bool = True) -> list[float]:
    env = None if numba else {"SPACE_CAPTURE_NUMBA": "0"}
    out = run_script(script, ["--single-episode", "--repeat", str(repeat)], pythonpath, env)
    return [float(x) for x in out.split()]


def single_against_baseline(rev: str, repeat: int, rounds: int) -> None:
    """The single episode (env + controller) now against ``rev``'s single path: ``rounds``
    rounds of fresh processes (``rev``, this tree, this tree without numba) back to back;
    the best time of each path and the median over the rounds of each round's ratio (the
    host's speed drifts between rounds, so a ratio of two bests can pair a fast moment with
    a slow one)."""
    import statistics

    with tempfile.TemporaryDirectory() as tmp:
        old_path, script = str(baseline_tree(rev, Path(tmp))), Path(__file__).resolve()
        runs = []  # per round: (old, new, plain), each [zero, clik, fis-clik]
        for _ in range(rounds):
            runs.append(
                (_child(script, old_path, repeat), _child(script, None, repeat), _child(script, None, repeat, False))
            )
    for c, name in enumerate(("zero", "clik", "fis-clik")):
        best = [min(r[p][c] for r in runs) for p in range(3)]
        ratio = [statistics.median(r[p][c] / r[0][c] for r in runs) for p in (1, 2)]
        print(
            f"{name:>9} single episode (env + controller), this tree / {rev}: {best[1]:6.1f} / {best[0]:6.1f} ms, "
            f"median ratio {ratio[0]:4.2f} x (with SPACE_CAPTURE_NUMBA=0: {best[2]:6.1f} ms, {ratio[1]:4.2f} x; "
            f"{rounds} rounds)"
        )


class _ZeroCached:
    name = "zero"
    _tau = np.zeros(5)

    def reset(self, scenario=None):
        pass

    def __call__(self, obs):
        return self._tau


if __name__ == "__main__":
    main()
