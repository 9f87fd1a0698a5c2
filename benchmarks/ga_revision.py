"""The paper's full GA on this tree against an earlier revision, in alternated fresh processes.

``benchmarks/train_speed.py --full`` compares the GA with its physics floor in one run; on
a host whose speed drifts by up to 2x within minutes, a change of a tenth is lost in that
drift. This script times what such a change does: each round runs the full GA (100 x 20,
Table 4, 2 workers, no video or progress bar: ``Trainer.run`` as ``_full_ga`` in
``train_speed.py`` times it, from the trainer's construction to its outputs) once on this
tree and once on ``--baseline``, each in a fresh process, alternated, the order swapped
every round, after a one-generation GA on each (a revision's copy compiles its numba
kernels at its first run). Reported: each run's wall time, the median over the rounds of the ratio
baseline / this tree, the ratio of the fastest runs, and whether both find the same best
Lambda, bit for bit.

Usage: python benchmarks/ga_revision.py --baseline REV [--rounds 4] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from revision import baseline_tree, run_script  # benchmarks/revision.py

#: a fresh process's full GA: its wall time [s] and best genes as JSON on stdout
_RUN = """
import json, sys, tempfile, time
from space_capture.train import GASettings, Trainer
if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        settings = GASettings(generations=int(sys.argv[2])) if len(sys.argv) > 2 else GASettings()
        r = Trainer(settings, out, workers=int(sys.argv[1]), progress=False, video=False).run()
        wall = time.perf_counter() - start
    print(json.dumps({"wall": wall, "best_J": r.best_J, "genes": [float(g) for g in r.best_genes]}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="the git revision to compare with")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "full_ga.py"
        script.write_text(_RUN)
        trees = {"this tree": None, a.baseline: str(baseline_tree(a.baseline, Path(tmp)))}
        runs: dict[str, list[dict]] = {name: [] for name in trees}
        for tree in trees.values():  # a one-generation GA first: numba compiles a fresh copy's kernels once
            run_script(script, [str(a.workers), "1"], tree)
        for r in range(a.rounds):
            order = list(trees) if r % 2 == 0 else list(reversed(trees))
            for name in order:
                out = run_script(script, [str(a.workers)], trees[name])
                runs[name].append(json.loads(out.strip().splitlines()[-1]))
            print(
                f"round {r + 1}: this tree {runs['this tree'][-1]['wall']:.2f} s, "
                f"{a.baseline} {runs[a.baseline][-1]['wall']:.2f} s",
                flush=True,
            )
    new, old = ([x["wall"] for x in runs[k]] for k in trees)
    ratio = statistics.median(o / n for o, n in zip(old, new, strict=True))
    same = all(x["genes"] == runs["this tree"][0]["genes"] for k in trees for x in runs[k])
    print(
        f"full paper GA ({a.workers} workers), {a.rounds} alternated rounds: this tree {min(new):.2f} s at best, "
        f"{a.baseline} {min(old):.2f} s; median of the rounds' ratios {ratio:.3f}x "
        f"faster, fastest against fastest {min(old) / min(new):.3f}x; same best Lambda on every run: {same}"
    )


if __name__ == "__main__":
    main()
