"""Why the predictive planner missed the tumbles it missed: each clear-window tumble that a
bench run did not capture, re-run and described.

    python benchmarks/envelope_misses.py docs/envelope.json docs/envelope_seed5.json [...] [--controller clik]

Reads ``bench --suite envelope --json`` outputs, re-runs each uncaptured tumble with a clear
window (predictive trajectory, ending at capture, ``--lambda paper_protocol`` for FIS+CLIK),
and prints per tumble: the planner's phases with their durations [s], the closest link 2
came to the docking axis while aligning [deg], the servicer's pitch and arm joint 1 then
[rad], and the kind of miss: an *align stall* (the docking never began) or a *late dock*
(the docking began but the capture second did not complete).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math

import gymnasium as gym

import space_capture  # noqa: F401  (registers the env)
from space_capture.controllers import make_controller
from space_capture.envs.envelope import envelope_suite
from space_capture.rollout import rollout
from space_capture.rotations import quat_to_matrix


def _tumble(name: str):
    _, seed, i = name.rsplit("-", 2)
    return envelope_suite(int(i) + 1, int(seed))[int(i)]


def describe(name: str, controller: str) -> str:
    kw = {"lambda_path": "paper_protocol"} if controller == "fis-clik" else {}
    ctrl = make_controller(controller, trajectory="predictive", **kw)
    tumble = _tumble(name)
    r = rollout(gym.make("SpaceCapture-v0", scenario=tumble, terminate_on_capture=True), ctrl)
    own = ctrl.own
    phases = [f"{p} {len(list(g)) * tumble.control_dt:.1f}" for p, g in itertools.groupby(r.phase)]
    best, at = math.inf, None
    for k, phase in enumerate(r.phase):
        if phase != "align":
            continue
        own.set_positions(r.q[k])
        axis, _ = own.link2_axis()
        n = quat_to_matrix(r.target_quat[k])[:, 2]
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, -float(axis @ n)))))
        if tilt < best:
            best, at = tilt, k
    kind = "late dock" if "dock" in r.phase else "align stall"
    where = "" if at is None else f", pitch {r.q[at][1]:+.2f}, joint 1 {r.q[at][3]:+.2f}"
    closest = "—" if at is None else f"{best:.0f}"
    return f"{name:<18} {kind:<12} closest tilt {closest:>3} deg{where}; " + ", ".join(phases)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", nargs="+", help="bench --suite envelope --json files")
    ap.add_argument("--controller", default="clik")
    a = ap.parse_args()
    missed = []
    for path in a.results:
        with open(path) as f:
            rows = json.load(f)
        missed += [
            r["scenario"]
            for r in rows
            if r["controller"] == a.controller and r.get("window") == "clear" and not r["captured"]
        ]
    print(f"{a.controller}: {len(missed)} clear-window tumbles not captured")
    for name in missed:
        print(describe(name, a.controller))


if __name__ == "__main__":
    main()
