"""Multi-scenario fitness speed: one lockstep batch of every gene vector on every scenario,
against one batch per scenario (the path it replaced), measured side by side in one run.

    python benchmarks/multi_scenario_speed.py [--genes 18] [--n-train 16] [--rounds 3] [--workers 2] [--baseline REV]

The workload is one generation of ``benchmarks/robust_training.py``'s GA: ``--genes`` random
Lambdas (a generation's new individuals) scored on the training scenario plus the first
``--n-train`` clear envelope tumbles of seed 100, with the predictive trajectory, each
episode ending at capture, on a ``--workers`` process pool. Both paths run on the same pool
kind, each warmed up by one generation (its workers' vector envs built, numba compiled);
then ``--rounds`` rounds time one generation of each, alternated. ``--baseline`` (default:
the commit before the one batch, whose per-scenario batches also kept computing the rows
that had ended) times each round's generation on that revision too, in a fresh process of
its own (warmed up the same way) between this tree's rounds. The best time of each path
and the median of the rounds' ratios are printed, and every path must give the same J bit
for bit -- but with numba, the baseline revision's to 1e-9 relative: the compiled kernels
added since it (the env's step, FIS+CLIK's weights) round some sums in another order.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import space_capture  # noqa: F401
from space_capture.controllers import fis_jit
from space_capture.envs.scenario import load_scenario
from space_capture.train import PoolBackend
from space_capture.train.fitness import Evaluation, evaluate_batch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from revision import baseline_tree, run_script  # benchmarks/revision.py
from robust_training import clear_tumbles  # benchmarks/robust_training.py
from train_speed import random_lambdas  # benchmarks/train_speed.py

#: the fitness before one batch of all scenarios and the narrowing of ended rows
BASELINE = "cdbae0a"


def per_scenario(batch, problem, scenarios, penalty, trajectory, until_capture) -> list[Evaluation]:
    """The path replaced: one lockstep batch per scenario, their J summed in scenario order."""
    from space_capture.train.fitness import combine  # this tree's (the baseline runs only the one batch)

    parts = [evaluate_batch(batch, problem, s, penalty, trajectory, until_capture) for s in scenarios]
    return [combine(list(runs), penalty) for runs in zip(*parts, strict=True)]


class PerScenarioPool(PoolBackend):
    evaluator = staticmethod(per_scenario)


def _generation(pool, genes) -> tuple[float, list]:
    t0 = time.perf_counter()
    out = pool.map(genes)
    return time.perf_counter() - t0, [e.J for e in out]


def _setup(a) -> tuple:
    scenarios = (load_scenario("training"), *clear_tumbles(a.n_train, seed=100))  # robust_training.py's set
    return ("fis-clik", scenarios, 1e9), {"workers": a.workers, "trajectory": "predictive", "until_capture": True}


def _one_batch_only(a) -> None:
    """The one-batch path alone on round ``--first-round`` onwards, for a fresh process
    (``--baseline``): its times and J as JSON."""
    args, kw = _setup(a)
    with PoolBackend(*args, **kw) as pool:
        _generation(pool, random_lambdas(a.genes, seed=1))
        runs = [_generation(pool, random_lambdas(a.genes, seed=10 + r)) for r in range(a.first_round, a.rounds)]
    print(json.dumps({"times": [t for t, _ in runs], "J": [j for _, j in runs]}))


def _baseline_round(a, tree: str, r: int) -> tuple[float, list]:
    """Round ``r`` of the one-batch path on the baseline tree, in a fresh process."""
    argv = ["--one-batch-only", "--genes", str(a.genes), "--n-train", str(a.n_train), "--workers", str(a.workers)]
    argv += ["--first-round", str(r), "--rounds", str(r + 1)]
    got = json.loads(run_script(Path(__file__), argv, pythonpath=tree).strip().splitlines()[-1])
    return got["times"][0], got["J"][0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--genes", type=int, default=18)
    ap.add_argument("--n-train", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--baseline", default=BASELINE, help="a git revision to time too ('' for none)")
    ap.add_argument("--one-batch-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--first-round", type=int, default=0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one_batch_only:
        return _one_batch_only(a)
    args, kw = _setup(a)
    warm = random_lambdas(a.genes, seed=1)
    times: dict = {"one batch": [], "per scenario": []}
    drift: dict = {}  # per path: the largest relative difference of its J from the one batch's
    numba = fis_jit.ENABLED
    if a.baseline:
        times[a.baseline] = []
    with contextlib.ExitStack() as stack:
        tree = (
            str(baseline_tree(a.baseline, Path(stack.enter_context(tempfile.TemporaryDirectory()))))
            if a.baseline
            else ""
        )
        new = stack.enter_context(PoolBackend(*args, **kw))
        old = stack.enter_context(PerScenarioPool(*args, **kw))
        for pool in (new, old):
            _generation(pool, warm)
        for r in range(a.rounds):  # the paths alternated, each round on the same gene vectors
            genes = random_lambdas(a.genes, seed=10 + r)
            runs = {"one batch": _generation(new, genes), "per scenario": _generation(old, genes)}
            if a.baseline:
                runs[a.baseline] = _baseline_round(a, tree, r)
            j = runs["one batch"][1]
            for name, (t, jj) in runs.items():
                drift[name] = max(drift.get(name, 0.0), _check_j(r, name, jj, j, exact=name != a.baseline or not numba))
                times[name].append(t)
    episodes = a.genes * len(args[1])
    same = "the same J bit for bit on every path"
    if a.baseline and drift[a.baseline]:
        same = (
            f"the same J bit for bit on this tree's paths, {a.baseline}'s to {drift[a.baseline]:.1e} "
            "(numba: the compiled kernels added since round differently in the last bits)"
        )
    print(
        f"{a.genes} Lambdas x {len(args[1])} scenarios = {episodes} episodes per generation "
        f"(fis-clik, predictive, until capture), {a.workers} workers, {a.rounds} rounds; {same}"
    )
    print(f"{'path':<28}{'best [s]':>10}{'episodes/s':>12}{'one batch is':>14}")
    for name, ts in times.items():
        label = {"one batch": "one batch (this tree)", "per scenario": "per scenario (this tree)"}.get(
            name, f"{name} (fresh process)"
        )
        ratio = "" if name == "one batch" else f"{min(ts) / min(times['one batch']):.2f}x faster"
        print(f"{label:<28}{min(ts):>10.2f}{episodes / min(ts):>12.1f}{ratio:>14}")
    for name in list(times)[1:]:
        ratios = [o / n for n, o in zip(times["one batch"], times[name], strict=True)]
        print(f"one batch against {name}, median of the rounds' ratios: {statistics.median(ratios):.2f}x")
    print(f"penalised in the last round: {int(np.sum(np.asarray(j) >= 1e9))} of {a.genes}")


def _check_j(r: int, name: str, jj: list, j: list, exact: bool) -> float:
    """The largest relative difference of the J ``jj`` from ``j``; they must be equal (or,
    not ``exact``, within 1e-9 relative: the same episodes, rounded apart)."""
    rel = float(np.max(np.abs(np.subtract(jj, j)) / np.abs(j))) if len(j) == len(jj) else np.inf
    if (jj != j) if exact else not rel <= 1e-9:
        raise SystemExit(f"round {r}: {name}'s J differ from the one batch's: {jj} vs {j}")
    return rel


if __name__ == "__main__":
    main()
