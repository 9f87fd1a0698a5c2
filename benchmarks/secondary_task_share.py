"""How much of J the secondary task can move: CLIK with its weights against none.

Prints J (eq. 34) of CLIK on the paper's scenarios with the default weights
(p = 1, w = 0.05) and with the secondary task's weights set to 1e-9 (gamma ~ 0, leaving
only the null-space damping K_N), and the relative change. This bounds what any
weighting of gamma_1 and gamma_2 -- fuzzy or tuned -- can save.

Usage: python benchmarks/secondary_task_share.py
"""

from __future__ import annotations

import gymnasium as gym

import space_capture  # noqa: F401
from space_capture.controllers import CLIK
from space_capture.rollout import rollout


def main() -> None:
    for scenario in ("training", "testing"):
        env = gym.make("SpaceCapture-v0", scenario=scenario)
        full = rollout(env, CLIK())
        bare = rollout(env, CLIK(p=1e-9, w=1e-9))
        print(
            f"{scenario:>8}: J with secondary task {full.J:.1f}, with weights 1e-9 {bare.J:.1f} "
            f"({100 * (bare.J / full.J - 1):+.2f} %); collided without it: {bare.collided}"
        )


if __name__ == "__main__":
    main()
