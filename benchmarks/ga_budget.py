"""Where the paper GA's wall time goes: one full lockstep GA run (100 x 20, Table 4), its
time taken apart, next to its physics floor run.

``benchmarks/train_speed.py --full`` compares the GA's wall time with the physics floor;
this script says what fills the gap. It runs the GA once on a 2-worker pool whose workers
stamp each chunk's start and end (``time.perf_counter``, one clock for all processes on
Linux), and one checkpoint writer that times its encoding and writing, then runs the
floor (the GA's evaluations as bare episodes on 2 warmed worker processes,
:func:`train_speed.parallel_floor`). It prints:

  * the pool's start (its workers forked, or spawned and importing everything: see
    :func:`space_capture.train.backends.start_method`), and the first generation's map: the
    workers' start where it falls in the map, and their first chunk (building the envs,
    loading the compiled kernels), against a warm chunk;
  * the other generations: the slower worker's evaluation time summed over the maps,
    what the faster one waited for it (the imbalance), and the messages around them;
  * the main process between the maps: pygad's operators, the callbacks, the outputs;
  * the checkpoint thread's wall and CPU time, which overlaps the evaluations and takes
    CPU from them;
  * each part as a multiple of the floor run.

The stamps cost one file write per chunk. Figures are of one run on a noisy host, to be
read as shares, not timings.

Usage: python benchmarks/ga_budget.py [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_speed import parallel_floor  # benchmarks/train_speed.py

from space_capture.train import GASettings, PoolBackend, Trainer, checkpoint
from space_capture.train import ga as ga_module
from space_capture.train.backends import _chunks
from space_capture.train.fitness import evaluate_batch


def stamped_evaluate(chunk, *args):
    """:func:`evaluate_batch` on a worker, with the chunk's start and end [s] and the
    worker's pid."""
    start = time.perf_counter()
    out = evaluate_batch(chunk, *args)
    return start, time.perf_counter(), os.getpid(), out


class StampedPool(PoolBackend):
    """The GA's pool, recording per map its submit and return times and each chunk's stamps."""

    evaluator = staticmethod(stamped_evaluate)

    def __init__(self, *args, **kwargs):
        start = time.perf_counter()
        super().__init__(*args, **kwargs)  # starts the workers
        self.started_s = time.perf_counter() - start
        self.maps: list[tuple[float, float, list]] = []

    def map(self, genes):
        submit = time.perf_counter()
        parts = _chunks([np.asarray(g, float) for g in genes], self.workers)  # as PoolBackend.map splits them
        futures = [self._pool.submit(self.evaluator, c, *self.args) for c in parts]
        results = [f.result() for f in futures]
        self.maps.append((submit, time.perf_counter(), [(s, e, pid, len(o)) for s, e, pid, o in results]))
        return [ev for *_, o in results for ev in o]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    pools: list[StampedPool] = []

    def backend(problem, scenario, penalty, workers, dask, trajectory, timeout, **kw):
        pools.append(StampedPool(problem, scenario, penalty, workers, trajectory, kw.get("until_capture", False)))
        return pools[-1]

    saves: list[tuple[float, float]] = []  # (wall, thread CPU) [s] of each checkpoint
    save = checkpoint.save_checkpoint

    def timed_save(path, state):
        wall, cpu = time.perf_counter(), time.thread_time()
        save(path, state)
        saves.append((time.perf_counter() - wall, time.thread_time() - cpu))

    with (
        tempfile.TemporaryDirectory() as out,
        mock.patch.object(ga_module, "make_backend", backend),
        mock.patch.object(checkpoint, "save_checkpoint", timed_save),
    ):
        start = time.perf_counter()
        result = Trainer(GASettings(), out, workers=args.workers, progress=False, video=False).run()
        total = time.perf_counter() - start
    floor = parallel_floor(result.evaluations, min(args.workers, os.cpu_count() or 1))
    maps = pools[0].maps
    print(
        f"full paper GA, {args.workers} workers, {result.evaluations} evaluations in {len(maps)} maps: "
        f"{total:.2f} s = {total / floor:.2f}x the floor run ({floor:.2f} s); best J = {result.best_J:.4f}"
    )

    def line(label: str, seconds: float) -> None:
        print(f"  {label:<62} {seconds:6.2f} s  {seconds / floor:5.2f}x")

    (s0, e0, first), rest = maps[0], maps[1:]
    warm = np.median([(e - s) / n for _, _, chunks in rest for s, e, _, n in chunks])  # per row
    line(f"the pool's start ({pools[0].start_method}: the workers up, before the first map)", pools[0].started_s)
    line("first map (generation 0)", e0 - s0)
    line("  of which the workers' start before their first chunk", max(s for s, *_ in first) - s0)
    warm_up = max(e - s - n * warm for s, e, _, n in first)
    line("  their first chunks, less a warm chunk's time for as many rows", warm_up)
    slow = sum(max(e - s for s, e, *_ in chunks) for *_, chunks in rest)
    fast = sum(min(e - s for s, e, *_ in chunks) for *_, chunks in rest)
    line("the other maps", sum(e - s for s, e, _ in rest))
    line("  the slower worker's chunk, summed", slow)
    line("    of which the faster worker waited for it (imbalance)", slow - fast)
    line("  messages and the results' return", sum(e - s for s, e, _ in rest) - slow)
    between = total - sum(e - s for s, e, _ in maps) - pools[0].started_s
    line("the main process between the maps (pygad, callbacks, outputs)", between)
    wall, cpu = (sum(x) for x in zip(*saves, strict=True)) if saves else (0.0, 0.0)
    line(f"checkpoint thread ({len(saves)} writes, overlapping the maps): wall", wall)
    line("  its CPU time, taken from the workers' two cores", cpu)
    rows = sum(n for *_, chunks in rest for *_, n in chunks)
    print(
        f"  a warm chunk: {warm * 1e3:.2f} ms per row; the maps after the first evaluate {rows} rows, "
        f"{rows / max(1, len(rest)) / args.workers:.1f} per worker per map"
    )


if __name__ == "__main__":
    main()
