"""Linear momentum and the centre of mass on the free-floating base, with a controller acting.

For each physics step, one whole episode of the scenario with the controller on the
free-floating base: the largest |p| of the servicer-arm system, relative to the largest
momentum of the arm's links alone, the centre of mass's largest drift and the base's.

Usage: python benchmarks/momentum.py [--scenario training] [--controller clik]
"""

from __future__ import annotations

import argparse

import numpy as np

from space_capture.controllers import make_controller
from space_capture.envs import SpaceCaptureEnv
from space_capture.envs import floating as F
from space_capture.envs.observation import SLICES


def episode(scenario: str, controller: str, physics_dt: float) -> tuple[float, float, float, float]:
    env = SpaceCaptureEnv(scenario, base="free-floating", physics_dt=physics_dt)
    ctrl = make_controller(controller, base="free-floating")
    obs, _ = env.reset()
    ctrl.reset(env.scenario)
    m, d, b = env.model, env.data, env.base_idx
    arm = [m.body("link1").id, m.body("link2").id]
    com0 = d.subtree_com[b.body].copy()
    p_err = p_arm = com = drift = 0.0
    for _ in range(env.horizon):  # the bare env never truncates itself
        obs, _, term, _, _ = env.step(ctrl(obs))
        p_err = max(p_err, float(np.linalg.norm(F.linear_momentum(m, d, b))))
        p_arm = max(p_arm, float(np.linalg.norm(F.arm_momentum(m, d, arm))))
        com = max(com, float(np.linalg.norm(d.subtree_com[b.body] - com0)))
        drift = max(drift, float(np.linalg.norm(obs[SLICES["base_pos"]])))
        if term:
            break
    return p_err, p_arm, com, drift


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="training")
    ap.add_argument("--controller", default="clik")
    args = ap.parse_args()
    print(f"{args.controller} on {args.scenario}, free-floating base, RK4")
    rel = {}
    for dt in (0.01, 0.005):
        p_err, p_arm, com, drift = episode(args.scenario, args.controller, dt)
        rel[dt] = p_err / p_arm
        print(
            f"physics_dt {dt} s: max |p| {p_err:.3e} kg m/s = {rel[dt]:.3e} of the arm's max "
            f"momentum {p_arm:.2f} kg m/s; centre of mass drift {com:.2e} m; base drift {drift:.4f} m"
        )
    print(f"halving the step divides the momentum error by {rel[0.01] / rel[0.005]:.1f}")


if __name__ == "__main__":
    main()
