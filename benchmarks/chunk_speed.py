"""A GA worker's chunk against an earlier revision's, in alternated fresh processes.

    python benchmarks/chunk_speed.py [--rows 1 9] [--rounds 8] [--batches 12] [--baseline REV]

A chunk is what one pool worker evaluates of a generation: ``evaluate_batch`` of K random
Λ on the training scenario, the episodes in lockstep (9 rows: half of a 100 x 20 GA's
generation on 2 workers; 1 row: the fixed cost of a control step laid bare). Each round
runs this tree and ``--baseline`` (default: the tree of the round before) in a fresh
process each, alternated; a process warms up (the env, the compiled kernels) and times
``--batches`` chunks of fresh Λ. Reported per K: the least chunk time of each revision,
the ratio of the medians over the rounds of each process's least time (the host's speed
drifts between rounds; a process's least time is its quietest moment), and whether the
two revisions' J agree bit for bit.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from revision import baseline_tree, run_script  # benchmarks/revision.py
from train_speed import random_lambdas  # benchmarks/train_speed.py

#: the tree before this round's trimming of the lockstep's Python
BASELINE = "3e3cef7"


def _child(rows: int, batches: int) -> str:
    """``"least median J-sum"``: this process's chunk times [s] and the sum of every J."""
    from space_capture.train.fitness import evaluate_batch

    lams = random_lambdas(rows * (batches + 1), seed=1)
    evaluate_batch(lams[:rows], "fis-clik", "training")  # warm: the env, the kernels
    times, total = [], 0.0
    for b in range(1, batches + 1):
        start = time.perf_counter()
        res = evaluate_batch(lams[b * rows : (b + 1) * rows], "fis-clik", "training")
        times.append(time.perf_counter() - start)
        total += float(np.sum([e.J for e in res]))
    return f"{min(times)!r} {statistics.median(times)!r} {total!r}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", type=int, nargs="+", default=[1, 9], help="chunk sizes K")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--batches", type=int, default=12, help="chunks timed per process")
    ap.add_argument("--baseline", default=BASELINE, help="git revision to compare with")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        print(_child(a.child, a.batches))
        return
    script = Path(__file__).resolve()
    print(f"chunks of K random Lambda on the training scenario, fis-clik; {a.rounds} alternated rounds")
    with tempfile.TemporaryDirectory() as tmp:
        old_path = str(baseline_tree(a.baseline, Path(tmp)))
        for k in a.rows:
            argv = ["--child", str(k), "--batches", str(a.batches)]
            least: dict[str, list[float]] = {"new": [], "old": []}
            same = True
            for _ in range(a.rounds):
                out = {}
                for key, path in (("old", old_path), ("new", None)):
                    lo, _, total = run_script(script, argv, path).split()
                    least[key].append(float(lo))
                    out[key] = total
                same &= out["old"] == out["new"]
            new, old = statistics.median(least["new"]), statistics.median(least["old"])
            best_new, best_old = min(least["new"]) * 1e3, min(least["old"]) * 1e3
            print(
                f"K = {k:>2}: this tree {best_new:7.2f} ms / {a.baseline} {best_old:7.2f} ms (least);"
                f" medians of the least {new * 1e3:7.2f} / {old * 1e3:7.2f} ms: {old / new:.3f}x faster;"
                f" J bit for bit: {same}"
            )


if __name__ == "__main__":
    main()
