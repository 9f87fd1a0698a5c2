"""Where the target may be: the predictive planner on tumbles placed anywhere the scenario
format admits (beyond the envelope, which keeps the paper's position).

Each of ``--n`` tumbles draws, from one generator seeded by ``--seed``: a target position in a
uniformly random direction at a distance ``U[1, 5]`` m from the servicer centre (the whole
range of ``target.position``), a spin ``|omega| ~ U[0.05, 2]`` rad/s about a random axis (the
whole range of ``target.omega0``), a random attitude and an anisotropic inertia, on the
training scenario's servicer, for 30 s. CLIK and FIS+CLIK run each with the predictive
trajectory until capture. A placement whose initial state already has the arm touching the
target is refused by the env's reset (a :class:`~space_capture.errors.ScenarioError`) and
counted as refused. ``--baseline REV`` first runs the same placements on another git
revision (in a fresh process, :mod:`revision`), for the path a change replaced.
``--sweep DIST ...`` instead places a slowly spinning target at each distance in a grid of
directions from straight above to straight below (:func:`sweep`); ``--omega`` sets its
spin, ``--through`` runs each episode on for 30 s past a capture, and ``--baseline`` applies too.

Prints, per band of distance (nearer than the hold distance plus the servicer's keep-out,
within reach, beyond reach) and per controller: tumbles, refused, captured, collided, limit
violations and divergences, and lists every failing tumble.

Usage: python benchmarks/target_placement.py [--n 30] [--seed 11 [12 ...]] [--baseline REV]
       python benchmarks/target_placement.py --sweep DIST [DIST ...] [--omega WX WY WZ] [--through] [--baseline REV]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

import space_capture  # noqa: F401
from space_capture.controllers import make_controller
from space_capture.envs import load_scenario
from space_capture.errors import ScenarioError
from space_capture.rollout import rollout

CONTROLLERS = ("clik", "fis-clik")
#: distance bands [m]: the first hold point lies within the keep-out (about 2.27 m), the
#: capture point can be within reach (the reach 2.5 m plus the target's 0.5 m half size)
BANDS = ((1.0, 2.27, "near (< 2.27 m)"), (2.27, 3.0, "in reach (2.27-3 m)"), (3.0, 5.0, "beyond reach (> 3 m)"))


def placements(n: int, seed: int) -> list:
    rng = np.random.default_rng(seed)
    base = load_scenario("training")
    out = []
    for i in range(n):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        distance = rng.uniform(1.0, 5.0)
        w = rng.normal(size=3)
        w *= rng.uniform(0.05, 2.0) / np.linalg.norm(w)
        inertia = np.sort(rng.uniform(0.5, 2.0, size=3) * 18.0)
        inertia[2] = min(inertia[2], inertia[0] + inertia[1] - 1e-3)
        out.append(
            base.with_(
                name=f"placement-{seed}-{i:03d}",
                duration=30.0,
                target_position=tuple(float(x) for x in distance * u),
                target_omega0=tuple(float(x) for x in w),
                target_euler0=tuple(float(x) for x in rng.uniform(-np.pi, np.pi, 3)),
                target_inertia=tuple(float(x) for x in inertia),
            )
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--seed", type=int, nargs="+", default=[11], help="one or more seeds, each its own table")
    ap.add_argument("--baseline", metavar="REV", help="first run the same placements on git revision REV")
    ap.add_argument(
        "--sweep", type=float, nargs="+", metavar="DIST", help="instead, the grid of directions at these distances [m]"
    )
    ap.add_argument(
        "--omega", type=float, nargs=3, default=SWEEP_OMEGA, metavar="W", help="the sweep's target spin [rad/s]"
    )
    ap.add_argument(
        "--through",
        action="store_true",
        help="the sweep's episodes run on for 30 s past a capture (the retreat and the withdrawal included)",
    )
    args = ap.parse_args()
    if not args.sweep and (args.through or tuple(args.omega) != SWEEP_OMEGA):
        ap.error("--omega and --through apply to --sweep only")
    if not args.sweep and (args.n < 1 or min(args.seed) < 0):
        ap.error(f"--n={args.n} must be >= 1 and every --seed >= 0, got {args.seed}")
    if args.baseline:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from revision import baseline_tree, run_script  # benchmarks/revision.py

        if args.sweep:
            argv = ["--sweep", *(str(x) for x in args.sweep), "--omega", *(str(x) for x in args.omega)]
            argv += ["--through"] if args.through else []
        else:
            argv = ["--n", str(args.n), "--seed", *(str(x) for x in args.seed)]
        with tempfile.TemporaryDirectory() as tmp:
            print(f"== revision {args.baseline}")
            print(run_script(Path(__file__), argv, str(baseline_tree(args.baseline, Path(tmp)))), end="")
        print("== this tree")
    if args.sweep:
        for distance in args.sweep:
            sweep(distance, tuple(args.omega), args.through)
        return
    total = 0
    for seed in args.seed:
        total += report(args.n, seed)
    if len(args.seed) > 1:
        print(f"failing episodes over seeds {args.seed}: {total} of {2 * args.n * len(args.seed)}")


#: the sweep's directions: polar angles from straight above [deg], and azimuths [deg]
POLAR = (0, 10, 20, 30, 35, 40, 45, 150, 170, 180)
AZIMUTH = (0, 90, 180, 270)


#: the sweep's default target spin [rad/s]
SWEEP_OMEGA = (0.1, 0.1, 0.1)


def sweep(distance: float, omega: tuple = SWEEP_OMEGA, through: bool = False) -> None:
    """Each controller's outcome for a target at ``distance`` [m] in each direction of
    :data:`POLAR` x :data:`AZIMUTH`, spinning at ``omega`` [rad/s], for 20 s until capture:
    ``cap`` captured, ``ok`` held safely, ``ref`` refused at reset, else the failure. With
    ``through``, for 30 s whatever happens (after a capture the arm retreats, withdraws and
    may approach again): ``cap`` captured and no failure, ``c-div`` (``c-lim``, ``c-col``)
    captured, then failed; and per controller the count of captures and failures."""
    base = load_scenario("training")
    if through or omega != SWEEP_OMEGA:
        print(f"spin {list(omega)} rad/s" + (", whole 30 s episodes past any capture" if through else ""))
    print(f"target at {distance} m, polar angle from straight above [deg] across, azimuth down")
    for name in CONTROLLERS:
        print(f"{name:10s}" + "".join(f"{p:>6d}" for p in POLAR))
        cells = []
        for az in AZIMUTH:
            row = []
            for polar in POLAR:
                t, a = np.radians(polar), np.radians(az)
                d = np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])
                s = base.with_(
                    name=f"sweep-{polar}-{az}",
                    duration=30.0 if through else 20.0,
                    target_position=tuple(float(x) for x in distance * d),
                    target_omega0=tuple(float(x) for x in omega),
                )
                env = gym.make("SpaceCapture-v0", scenario=s, terminate_on_capture=not through)
                try:
                    r = rollout(env, make_controller(name, trajectory="predictive"), scenario=s, catch_errors=True)
                except ScenarioError:
                    row.append("ref")
                    continue
                finally:
                    env.close()
                checks = (("col", r.collided), ("lim", r.joint_limit_violated), ("div", r.diverged))
                flags = [k for k, bad in checks if bad]
                if through and r.captured and flags:
                    row.append(f"c-{flags[0]}")
                else:
                    row.append("cap" if r.captured else (flags[0] if flags else "ok"))
            print(f"{az:>10d}" + "".join(f"{x:>6s}" for x in row))
            cells += row
        if through:
            failed = sum(c not in ("cap", "ok", "ref") for c in cells)
            captured = sum(c == "cap" or c.startswith("c-") for c in cells)
            print(f"{name}: {captured} captured, {failed} failed")
    print()


def report(n: int, seed: int) -> int:
    """Run and print one seed's placements; returns its number of failing episodes."""
    scenarios = placements(n, seed)
    env = gym.make("SpaceCapture-v0", scenario=scenarios[0], terminate_on_capture=True)
    rows, failures = [], []
    for s in scenarios:
        distance = float(np.linalg.norm(s.target_position))
        try:
            env.reset(options={"scenario": s})
        except ScenarioError:
            rows += [(distance, c, "refused") for c in CONTROLLERS]
            continue
        for name in CONTROLLERS:
            r = rollout(env, make_controller(name, trajectory="predictive"), scenario=s, catch_errors=True)
            checks = (("collided", r.collided), ("limit", r.joint_limit_violated), ("diverged", r.diverged))
            flags = [k for k, bad in checks if bad]
            rows.append((distance, name, "captured" if r.captured else (flags[0] if flags else "held")))
            if flags:
                failures.append(
                    f"  {s.name} {name}: {', '.join(flags)}; target at {np.round(s.target_position, 2).tolist()} m, "
                    f"|omega| {np.linalg.norm(s.target_omega0):.2f} rad/s, least clearance {r.min_clearance_m:.3f} m"
                )
    print(f"{n} placements, seed {seed}; predictive trajectory, until capture, 30 s")
    heads = ("tumbles", "refused", "captured", "collided", "limit", "diverged")
    print(f"{'band':24s} {'controller':10s} " + " ".join(f"{h:>8s}" for h in heads))
    for lo, hi, label in BANDS:
        for name in CONTROLLERS:
            # each outcome counted once: a capture, else the first failure, else held or refused
            sel = [o for d, c, o in rows if c == name and lo <= d < hi + (hi == 5.0)]
            counts = [len(sel)] + [sel.count(k) for k in heads[1:]]
            print(f"{label:24s} {name:10s} " + " ".join(f"{c:8d}" for c in counts))
    print(f"failing episodes: {len(failures)}")
    for line in failures:
        print(line)
    return len(failures)


if __name__ == "__main__":
    main()
