"""Controller speed, measured side by side in one run.

Prints:
  * the cost of one control step of CLIK and FIS+CLIK (the controller call alone) as a
    ratio to bare ``mj_step`` for the same simulated time (one control interval);
  * a whole 5 s FIS+CLIK episode of the training scenario (env + controller) as a ratio to
    the bare physics of that episode (``mj_step`` for the same number of physics steps);
  * a predictive-trajectory episode against a direct one (the paper's reference);
  * the vectorised FIS against scikit-fuzzy's ``ControlSystemSimulation`` on the same inputs.

Usage: python benchmarks/controller_speed.py [--repeat N]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import space_capture  # noqa: F401
from space_capture.controllers import (CLIK, FISCLIK, default_lambda, make_controller, systems_from_lambda,
                                      to_skfuzzy)
from space_capture.rollout import rollout


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()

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
    print(f"bare physics: {t_bare * 1e3:.2f} ms per 5 s episode ({n_phys} mj_step, "
          f"{t_bare_step * 1e6:.0f} us per 0.1 s control interval)")
    for ctrl in (CLIK(), FISCLIK()):
        t = best_of(lambda: [ctrl(obs) for _ in range(50)], args.repeat) / 50
        print(f"{ctrl.name:>9} control step: {t * 1e6:7.0f} us = {t / t_bare_step:5.2f} x bare "
              f"mj_step over the same 0.1 s")

    gym_env = gym.make("SpaceCapture-v0", scenario="training")
    for ctrl in (CLIK(), FISCLIK()):
        t = best_of(lambda: rollout(gym_env, ctrl), args.repeat)
        print(f"{ctrl.name:>9} episode (env + controller): {t * 1e3:6.1f} ms = "
              f"{t / t_bare:5.2f} x bare physics of the episode")
    for name in ("clik", "fis-clik"):  # the capture planner against the paper's reference
        direct, planned = (make_controller(name, trajectory=tr) for tr in ("direct", "predictive"))
        t_d = t_p = float("inf")
        for _ in range(args.repeat):  # interleaved, so that both see the same machine load
            t_d = min(t_d, best_of(lambda: rollout(gym_env, direct), 1))
            t_p = min(t_p, best_of(lambda: rollout(gym_env, planned), 1))
        print(f"{name:>9} episode, predictive / direct trajectory: {t_p * 1e3:6.1f} / {t_d * 1e3:6.1f} ms "
              f"= {t_p / t_d:4.2f} x")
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
    t_np = best_of(lambda: [fis1(u, v) for u, v in zip(a1, a2)], args.repeat) / a1.size
    print(f"FIS1 per evaluation: scikit-fuzzy {t_sk * 1e6:.0f} us, vectorised numpy (5 inputs "
          f"per call) {t_np * 1e6:.1f} us: speed-up {t_sk / t_np:.0f} x")


class _ZeroCached:
    name = "zero"
    _tau = np.zeros(5)

    def reset(self, scenario=None):
        pass

    def __call__(self, obs):
        return self._tau


if __name__ == "__main__":
    main()
