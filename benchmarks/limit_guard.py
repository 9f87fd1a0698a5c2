"""The predictive planner's joint-limit guard against the planner without it.

    python benchmarks/limit_guard.py --share 0.9 --phases align --seeds 0 5 77 200

The red team's envelope seeds 77 and 200 each held a tumble where CLIK left arm joint 1's
range (README, "What this shows"). The guard
(:attr:`~space_capture.controllers.trajectory.Predictive.limit_guard`) gives the window up
and withdraws as soon as a coordinate with a range (eq. 35: the pitch, joint 1) is past
``--share`` of its half range and moving outward, while the planner is in one of
``--phases`` (shipped: 0.9, while aligning). For each seed and controller (CLIK, FIS+CLIK
with ``paper_protocol``), the planner without the guard and with it (``--share``,
``--phases``) run every tumble of ``envelope_suite(--n, seed)`` to capture (as ``bench
--trajectory predictive --until-capture``); the script prints the captures and violations
of each, and every tumble whose outcome differs.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
from tqdm.auto import tqdm

import space_capture  # noqa: F401  (registers the env)
from space_capture.controllers import make_controller
from space_capture.controllers.trajectory import Predictive
from space_capture.envs.envelope import envelope_suite
from space_capture.rollout import rollout

CONTROLLERS = {"clik": {}, "fis-clik": {"lambda_path": "paper_protocol"}}


def planner(share: float | None, phases: tuple[str, ...]) -> Predictive:
    """The predictive planner with the guard at ``share`` in ``phases`` (None: without it)."""
    p = Predictive()
    p.limit_guard, p.guard_phases = share, phases
    return p


def outcome(tumble, controller: str, trajectory) -> tuple:
    ctrl = make_controller(controller, trajectory=trajectory, **CONTROLLERS[controller])
    r = rollout(gym.make("SpaceCapture-v0", scenario=tumble, terminate_on_capture=True), ctrl)
    return bool(r.captured), bool(r.joint_limit_violated), bool(r.collided), r.capture_time_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--share", type=float, default=0.9, help="of the half range, past which the guard withdraws")
    ap.add_argument("--phases", nargs="+", default=["align"], help="the planner's phases in which it acts")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 5, 77, 200])
    ap.add_argument("--n", type=int, default=100, help="tumbles per seed")
    args = ap.parse_args()
    print(f"guard: past {args.share:g} of the half range, moving outward, in {', '.join(args.phases)}")
    for seed in args.seeds:
        tumbles = envelope_suite(args.n, seed)
        for controller in CONTROLLERS:
            shipped, guarded, changed = [], [], []  # without the guard, with it
            for t in tqdm(tumbles, desc=f"seed {seed} {controller}", leave=False):
                a = outcome(t, controller, planner(None, ()))
                b = outcome(t, controller, planner(args.share, tuple(args.phases)))
                shipped.append(a)
                guarded.append(b)
                if a != b:
                    changed.append(f"{t.name}: {_show(a)} -> {_show(b)}")
            print(f"seed {seed} {controller:8s} without {_totals(shipped)}; guarded {_totals(guarded)}")
            for line in changed:
                print(f"    {line}")


def _totals(rows: list) -> str:
    return f"captured {sum(r[0] for r in rows)}, limit {sum(r[1] for r in rows)}, collided {sum(r[2] for r in rows)}"


def _show(r: tuple) -> str:
    captured, limit, collided, at = r
    flags = [f"captured at {at:.1f} s" if captured else "not captured"]
    flags += ["limit"] * limit + ["collided"] * collided
    return ", ".join(flags)


if __name__ == "__main__":
    main()
