"""A training pool's start, its workers forked against spawned, alternated in one run.

Times, per round and per start method (:func:`space_capture.train.backends.start_method`
forced to each in turn, the order swapped every round): the pool's construction, its
first map (the paper GA's generation 0: 20 random Lambda on the training scenario, whose
chunks wait for the workers to be up and warm: the envs built, the compiled kernels
loaded), and the median of ``--maps`` warm maps of 18 (a later generation), which the start
method should not change. Reported: each round's figures and the medians over the rounds.

Usage: python benchmarks/pool_start.py [--rounds 3] [--maps 20] [--workers 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from unittest import mock

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_speed import random_lambdas  # benchmarks/train_speed.py

from space_capture.train import backends


def _timed_pool(method: str, lams: list, maps: int, workers: int) -> tuple[float, float, float]:
    """(construction, first map, median warm map) [s] of a pool whose workers start by ``method``."""
    with mock.patch.object(backends, "start_method", lambda: method):
        t0 = time.perf_counter()
        with backends.PoolBackend("fis-clik", "training", 1e9, workers=workers) as pool:
            t1 = time.perf_counter()
            pool.map(lams[:20])
            t2 = time.perf_counter()
            warm = []
            for g in range(maps):
                t = time.perf_counter()
                pool.map(lams[20 + 18 * g : 20 + 18 * (g + 1)])
                warm.append(time.perf_counter() - t)
    return t1 - t0, t2 - t1, statistics.median(warm)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--maps", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    lams = random_lambdas(20 + 18 * a.maps, seed=3)
    got: dict[str, list] = {"fork": [], "spawn": []}
    for r in range(a.rounds):
        for method in ("fork", "spawn") if r % 2 == 0 else ("spawn", "fork"):
            got[method].append(_timed_pool(method, lams, a.maps, a.workers))
            start, first, warm = got[method][-1]
            print(
                f"round {r + 1} {method:5}: construction {start:.2f} s, first map {first:.2f} s, "
                f"start to first result {start + first:.2f} s; warm map {warm * 1e3:.0f} ms",
                flush=True,
            )
    med = {m: [statistics.median(x[i] for x in v) for i in range(3)] for m, v in got.items()}
    f, s = (med[m][0] + med[m][1] for m in ("fork", "spawn"))
    print(
        f"{a.workers} workers, medians over {a.rounds} rounds: start to first result fork {f:.2f} s, spawn {s:.2f} s "
        f"(fork saves {s - f:.2f} s); warm map fork {med['fork'][2] * 1e3:.0f} ms, spawn {med['spawn'][2] * 1e3:.0f} ms"
    )


if __name__ == "__main__":
    main()
