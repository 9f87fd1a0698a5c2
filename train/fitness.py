"""The GA's fitness (eq. 34): ``J = int tau^T tau dt + Delta`` from one rollout.

``Delta = penalty`` (1e9, as in the paper) when the episode violates a joint limit,
collides, diverges or fails in any other way (an exception in the controller or the
env during the episode is caught, logged and scored ``Delta``: it never aborts a training
run). What is not an episode outcome -- a scenario that cannot be loaded, a gene vector
the problem rejects -- raises the project's error and stops the run. The
episode stops at the first violation, since the penalty is then certain, so a penalised
J is the partial effort plus ``Delta``. pygad maximises, so its fitness is ``-J``.

A batch of gene vectors (a backend's share of a generation) runs in lockstep: one vector env
of N rows steps all the episodes together (:func:`~space_capture.rollout.rollout_batch`).
Each process keeps that vector env and one controller batched over its rows
(:mod:`~space_capture.controllers`, one gene vector per row) per (problem, scenario) and only
swaps the genes in (:func:`evaluate_batch`), so nothing heavy is rebuilt or pickled per
generation. A row's J does not depend on the other rows of its batch, so every backend and
every split of a generation gives the same numbers. Given
several scenarios, the fitness is the sum of their J (beyond the paper, which trains on
one), penalised once if any of them fails.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from space_capture.envs.capture_env import SpaceCaptureEnv

log = logging.getLogger("space_capture.train")

PENALTY = 1e9


@dataclass(frozen=True)
class Evaluation:
    J: float  # eq. 34 with the penalty
    effort: float  # int tau^T tau dt alone
    penalised: bool
    failure: str | None = None


_CACHE: dict = {}


def _workspace(problem_name: str, scenario, trajectory: str, n: int, until_capture: bool = False):
    """The problem, a vector env of at least ``n`` rows and one controller batched over
    them for ``scenario``, kept per process so that nothing heavy is rebuilt per generation
    (a larger batch than any before grows the vector env once)."""
    import space_capture  # noqa: F401
    from space_capture.envs.scenario import load_scenario
    from space_capture.envs.vector_env import SpaceCaptureVectorEnv
    from space_capture.train.problems import get_problem

    key = (problem_name, scenario if isinstance(scenario, str) else repr(scenario), trajectory, until_capture)
    cached = _CACHE.get(key)
    if cached is None or cached[1].num_envs < n:
        sc = load_scenario(scenario)
        problem = get_problem(problem_name)
        if cached is not None:
            cached[1].close()
        venv = SpaceCaptureVectorEnv(n, nthread=0, scenario=sc, terminate_on_capture=until_capture)
        _CACHE[key] = (problem, venv, problem.make_controller(trajectory, base=venv.envs[0].base), sc)
    return _CACHE[key]


def evaluate(
    genes,
    problem_name: str,
    scenario,
    penalty: float = PENALTY,
    trajectory: str = "direct",
    until_capture: bool = False,
) -> Evaluation:
    """Score one gene vector (:func:`evaluate_batch` of one)."""
    return evaluate_batch([genes], problem_name, scenario, penalty, trajectory, until_capture)[0]


def evaluate_batch(
    batch: list,
    problem_name: str,
    scenario,
    penalty: float = PENALTY,
    trajectory: str = "direct",
    until_capture: bool = False,
) -> list[Evaluation]:
    """Score gene vectors on one scenario, or on a tuple of scenarios (the sum of their J;
    penalised if any episode fails). Every episode, of every gene vector on every scenario,
    runs in one lockstep batch (:func:`~space_capture.rollout.rollout_batch`; one batch per
    group of scenarios that share a control step and a base), so that the fixed cost of a
    control step is shared by all of them. Deterministic, and each row's result is
    independent of the others in its batch; never raises for an episode outcome. With
    ``until_capture`` (beyond the paper) each episode ends at capture (the env's
    ``terminate_on_capture``), so J is the effort up to the capture."""
    from space_capture.checks import short_repr
    from space_capture.envs.scenario import load_scenario
    from space_capture.errors import ScenarioError

    if not batch:
        return []
    # Loading the scenarios and applying the genes are not episode outcomes: a failure there
    # (an unloadable file, a gene vector the problem rejects) stops the run with its message.
    several = isinstance(scenario, (tuple, list))
    if several and not scenario:
        raise ScenarioError(f"scenario={short_repr(scenario)}: name at least one scenario")
    scenarios = [load_scenario(s) for s in scenario] if several else [load_scenario(scenario)]
    genes = np.array([np.asarray(g, dtype=float) for g in batch])
    per: list = [None] * len(scenarios)  # per scenario: one Evaluation per gene vector
    for group in _groups(scenarios):
        runs_of_group = _runs(genes, problem_name, group, penalty, trajectory, until_capture)
        for (i, _), runs in zip(group, runs_of_group, strict=True):
            per[i] = runs
    return [combine([p[g] for p in per], penalty) for g in range(len(batch))]


def combine(parts: list[Evaluation], penalty: float = PENALTY) -> Evaluation:
    """One gene vector's fitness on several scenarios from its :class:`Evaluation` on each:
    the sum of their efforts in scenario order, penalised once if any failed, with the
    first failure's text (one part: that part)."""
    bad = [p for p in parts if p.penalised]
    effort = float(sum(p.effort for p in parts))
    return Evaluation(effort + (penalty if bad else 0.0), effort, bool(bad), bad[0].failure if bad else None)


def _evaluation(J: float, failed: bool, failure: str | None, penalty: float) -> Evaluation:
    """One episode's :class:`Evaluation`: a non-finite J counts as a failure of effort 0."""
    finite = bool(np.isfinite(J))
    effort = float(J) if finite else 0.0
    failed = bool(failed) or not finite
    return Evaluation(effort + (penalty if failed else 0.0), effort, failed, failure)


def _groups(scenarios: list) -> list[list[tuple[int, object]]]:
    """The scenarios (with their indices) in groups that one vector env can step together:
    the same control step and base, in order of first appearance."""
    groups: dict = {}
    for i, s in enumerate(scenarios):
        groups.setdefault((s.control_dt, s.base), []).append((i, s))
    return list(groups.values())


def _runs(
    genes: np.ndarray, problem_name: str, group: list, penalty: float, trajectory: str, until_capture: bool
) -> list:
    """Every gene vector on every scenario of ``group`` (:func:`_groups`) as one lockstep
    batch, scenario-major: for each scenario, one :class:`Evaluation` per gene vector."""
    from space_capture.rollout import rollout_batch

    n, scenarios = len(genes), [s for _, s in group]
    problem, venv, ctrl, _ = _workspace(problem_name, scenarios[0], trajectory, n * len(scenarios), until_capture)
    problem.apply(ctrl, np.tile(genes, (len(scenarios), 1)))  # one row per (scenario, gene vector)
    # The episodes themselves never raise: a controller or env failure is a penalised outcome.
    r = rollout_batch(venv, ctrl, [s for s in scenarios for _ in range(n)], stop_on_failure=True)
    for failure in r.failure:
        if failure:
            log.info("rollout failed: %s", failure)
    rows = [_evaluation(r.J[i], r.failed[i], r.failure[i], penalty) for i in range(n * len(scenarios))]
    return [rows[k * n : (k + 1) * n] for k in range(len(scenarios))]


def evaluate_episodes(
    batch: list,
    problem_name: str,
    scenario,
    penalty: float = PENALTY,
    trajectory: str = "direct",
    until_capture: bool = False,
) -> list[Evaluation]:
    """The reference path: the same scores as :func:`evaluate_batch`, one single-env
    :func:`~space_capture.rollout.rollout` per gene vector and scenario (how the GA ran
    before the lockstep core; kept for the tests and ``benchmarks/train_speed.py``)."""
    import gymnasium as gym

    from space_capture.envs.scenario import load_scenario
    from space_capture.rollout import rollout
    from space_capture.train.problems import get_problem

    scenarios = scenario if isinstance(scenario, (tuple, list)) else (scenario,)
    problem, out = get_problem(problem_name), []
    envs = [
        gym.make("SpaceCapture-v0", scenario=load_scenario(s), terminate_on_capture=until_capture) for s in scenarios
    ]
    ctrl = problem.make_controller(trajectory, base=cast("SpaceCaptureEnv", envs[0].unwrapped).base)
    for genes in batch:
        problem.apply(ctrl, genes)
        runs = [rollout(env, ctrl, stop_on_failure=True, catch_errors=True) for env in envs]
        out.append(combine([_evaluation(r.J, r.failed, r.failure, penalty) for r in runs], penalty))
    return out
