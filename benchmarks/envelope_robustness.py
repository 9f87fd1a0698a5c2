"""The predictive trajectory on the tumbling envelope with a wrong model and the paper's
disturbance: collisions, limit violations, divergences and captures.

Every tumble of ``envelope_suite(n, seed)`` gets the testing scenario's disturbance
(Table 5) instead of its own, and each controller a ``model_error`` (relative error of the
servicer's, the links' and the target's masses and inertias, eq. 20 prediction included).

Usage: python benchmarks/envelope_robustness.py [--n 100] [--seed 0] [--model-error 0.1]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
from tqdm.auto import tqdm

import space_capture  # noqa: F401
from space_capture.controllers import make_controller
from space_capture.envs.envelope import envelope_suite, oracle
from space_capture.envs.scenario import load_scenario
from space_capture.rollout import rollout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model-error", type=float, default=0.1)
    args = ap.parse_args()
    disturbance = load_scenario("testing").disturbance
    env = gym.make("SpaceCapture-v0", scenario="training", terminate_on_capture=True)
    tumbles = envelope_suite(args.n, args.seed)
    labels = [oracle(s).label for s in tumbles]
    print(
        f"envelope seed {args.seed}, {args.n} tumbles, model_error={args.model_error}, "
        f"paper disturbance; clear / marginal / none = "
        + " / ".join(str(labels.count(k)) for k in ("clear", "marginal", "none"))
    )
    for name in ("clik", "fis-clik"):
        counts = dict(collided=0, limit=0, diverged=0, clear=0, captured_clear=0)
        for i, (s, label) in enumerate(tqdm(list(zip(tumbles, labels, strict=True)), desc=name)):
            ctrl = make_controller(
                name,
                lambda_path="paper_protocol",
                trajectory="predictive",
                model_error=args.model_error,
                model_error_seed=i,
            )
            r = rollout(env, ctrl, scenario=s.with_(disturbance=disturbance), catch_errors=True)
            counts["collided"] += r.collided
            counts["limit"] += r.joint_limit_violated
            counts["diverged"] += r.diverged
            counts["clear"] += label == "clear"
            counts["captured_clear"] += r.captured and label == "clear"
        print(
            f"{name}: collided {counts['collided']}, limit {counts['limit']}, diverged "
            f"{counts['diverged']}, captured {counts['captured_clear']}/{counts['clear']} of the "
            f"tumbles with a clear window"
        )


if __name__ == "__main__":
    main()
