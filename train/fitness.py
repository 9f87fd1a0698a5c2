"""The GA's fitness (eq. 34): ``J = int tau^T tau dt + Delta`` from one rollout.

``Delta = penalty`` (1e9, as in the paper) when the episode violates a joint limit,
collides, diverges or fails in any other way (an exception in the controller or the
env during the episode is caught, logged and scored ``Delta``: it never aborts a training
run). What is not an episode outcome -- a scenario that cannot be loaded, a gene vector
the problem rejects -- raises the project's error and stops the run. The
episode stops at the first violation, since the penalty is then certain, so a penalised
J is the partial effort plus ``Delta``. pygad maximises, so its fitness is ``-J``.

Each process keeps one env and one controller per (problem, scenario) and only swaps the
genes in (:func:`evaluate`), so nothing heavy is rebuilt or pickled per evaluation. Given
several scenarios, the fitness is the sum of their J (beyond the paper, which trains on
one), penalised once if any of them fails.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

log = logging.getLogger("space_capture.train")

PENALTY = 1e9


@dataclass(frozen=True)
class Evaluation:
    J: float  # eq. 34 with the penalty
    effort: float  # int tau^T tau dt alone
    penalised: bool
    failure: str | None = None


_CACHE: dict = {}


def _workspace(problem_name: str, scenario, trajectory: str = "direct"):
    import gymnasium as gym

    import space_capture  # noqa: F401
    from space_capture.envs.scenario import load_scenario
    from space_capture.train.problems import get_problem

    key = (problem_name, scenario if isinstance(scenario, str) else repr(scenario), trajectory)
    if key not in _CACHE:
        sc = load_scenario(scenario)
        problem = get_problem(problem_name)
        env = gym.make("SpaceCapture-v0", scenario=sc)
        _CACHE[key] = (problem, env, problem.make_controller(trajectory, base=env.unwrapped.base), sc)
    return _CACHE[key]


def evaluate(genes, problem_name: str, scenario, penalty: float = PENALTY,
             trajectory: str = "direct") -> Evaluation:
    """Score one gene vector on one scenario, or on a tuple of scenarios (the sum of their
    J; penalised if any episode fails). Deterministic; never raises."""
    if isinstance(scenario, (tuple, list)):
        parts = [evaluate(genes, problem_name, s, penalty, trajectory) for s in scenario]
        bad = [p for p in parts if p.penalised]
        effort = float(sum(p.effort for p in parts if np.isfinite(p.effort)))
        return Evaluation(effort + (penalty if bad else 0.0), effort, bool(bad),
                          bad[0].failure if bad else None)
    from space_capture.rollout import rollout

    # Loading the scenario and applying the genes are not episode outcomes: a failure there
    # (an unloadable file, a gene vector the problem rejects) stops the run with its message.
    problem, env, ctrl, sc = _workspace(problem_name, scenario, trajectory)
    problem.apply(ctrl, genes)
    # The episode itself never raises: a controller or env failure is a penalised outcome.
    r = rollout(env, ctrl, scenario=sc, stop_on_failure=True, catch_errors=True)
    if r.failure:
        log.info("rollout failed: %s", r.failure)
    effort = float(r.J) if np.isfinite(r.J) else 0.0
    bad = r.failed or not np.isfinite(r.J)
    return Evaluation(effort + (penalty if bad else 0.0), effort, bad, r.failure)


def evaluate_batch(batch: list, problem_name: str, scenario, penalty: float = PENALTY,
                   trajectory: str = "direct") -> list[Evaluation]:
    return [evaluate(g, problem_name, scenario, penalty, trajectory) for g in batch]
