"""The payoff of the batched core: a Lambda trained on the tumbling envelope (issue #8).

Trains FIS+CLIK's Lambda with the predictive trajectory, at the paper's full Table 4
budget (population 20, 100 generations), on the paper's training scenario plus the first
``--n-train`` envelope tumbles of seed ``--train-seed`` that the capture-window oracle
labels *clear*, each episode ending at capture (``--until-capture``: J is the effort up to
the capture, the envelope benchmark's protocol). Then benchmarks CLIK, FIS+CLIK with the
shipped Lambdas and FIS+CLIK with the new one on held-out envelope suites (seeds
``--heldout-seed``, 0 and 5 by default, never trained on).

Every step is a ``space-capture`` command, printed before it runs, so each figure can be
reproduced by hand. Steps whose outputs exist are skipped, and an interrupted training
resumes from its checkpoint (``train --resume``): the script survives interruption.

    python benchmarks/robust_training.py --out runs/robust --markdown docs/robust_training.md
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

from space_capture.envs.envelope import envelope_suite, oracle
from space_capture.fileio import write_atomic

LAMBDAS = ("paper_protocol", "multi_scenario")


def run(cmd: list[str]) -> float:
    """Run one CLI command (printed first); its wall time [s]."""
    print("$ " + shlex.join(cmd), file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def clear_tumbles(n: int, seed: int) -> list:
    """The first ``n`` clear-window tumbles of envelope seed ``seed``."""
    picked, k = [], 0
    while len(picked) < n:
        k += 4 * n
        picked = [s for s in envelope_suite(k, seed) if oracle(s).label == "clear"][:n]
    return picked


def training_tumbles(out: Path, n: int, seed: int) -> list[Path]:
    """The first ``n`` clear-window tumbles of envelope seed ``seed``, written as TOML."""
    picked = clear_tumbles(n, seed)
    folder = out / "scenarios"
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for s in picked:
        path = folder / f"{s.name}.toml"
        write_atomic(path, s.to_toml(), "scenario file")
        paths.append(path)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/robust"))
    ap.add_argument("--n-train", type=int, default=16)
    ap.add_argument("--train-seed", type=int, default=100)
    ap.add_argument("--heldout-n", type=int, default=100)
    ap.add_argument("--heldout-seed", type=int, nargs="+", default=[0, 5])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--markdown", type=Path, default=None, help="write the report as Markdown to FILE")
    a = ap.parse_args(argv)
    exe = [sys.executable, "-m", "space_capture.cli"]
    ga = a.out / "ga"
    times = {}
    if not (ga / "best.json").exists():
        paths = training_tumbles(a.out, a.n_train, a.train_seed)
        if (ga / "checkpoint.json").exists():
            cmd = [*exe, "train", "--resume", str(ga), "--workers", str(a.workers), "--no-video"]
        else:
            cmd = [*exe, "train", "--problem", "fis-clik", "--trajectory", "predictive", "--until-capture"]
            cmd += ["--scenario", "training", *[x for p in paths for x in ("--scenario", str(p))]]
            cmd += ["--workers", str(a.workers), "--out", str(ga), "--no-video"]
        times["train"] = run([*cmd, "--json", str(a.out / "train.json")])
    train = json.loads((a.out / "train.json").read_text())
    runs = {"trained": ["--controller", "clik", "--controller", "fis-clik", "--lambda", str(ga / "best.json")]}
    runs.update({lam: ["--controller", "fis-clik", "--lambda", lam] for lam in LAMBDAS})
    lines = [
        "# A Lambda trained on the tumbling envelope",
        "",
        f"Made by `python benchmarks/robust_training.py --out {a.out}`: FIS+CLIK's Lambda trained with "
        f"the predictive trajectory on the training scenario and the first {a.n_train} clear tumbles of "
        f"envelope seed {a.train_seed}, each episode ending at capture (`train --until-capture`), at the "
        "full Table 4 budget (population 20, 100 generations).",
        "",
        f"Training: {train['evaluations']} evaluations, {train['generations']} generations, "
        f"best J = {train['best_J']:.1f}, wall time {train['wall_time_s']:.0f} s on {a.workers} workers.",
        "",
        f"Held out (envelope seeds {', '.join(map(str, a.heldout_seed))}, never trained on; "
        "`--trajectory predictive --until-capture`). `trained` is the new Lambda; CLIK has none:",
    ]
    for seed in a.heldout_seed:
        bench = [*exe, "bench", "--suite", "envelope", "--n", str(a.heldout_n), "--seed", str(seed)]
        bench += ["--trajectory", "predictive", "--until-capture", "--no-progress"]
        rows = []
        for name, extra in runs.items():
            md, js = a.out / f"heldout{seed}_{name}.md", a.out / f"heldout{seed}_{name}.json"
            if not md.exists():
                times[f"bench {seed} {name}"] = run([*bench, *extra, "--markdown", str(md), "--json", str(js)])
            table = md.read_text().strip().splitlines()
            header = table[:2]
            for row in table[2:]:
                lam = "—" if row.startswith("| clik ") else f"`{name}`"
                rows.append(f"| {lam} {row}")
        lines += ["", f"Seed {seed}:", "", "| Λ " + header[0], "|---" + header[1], *rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.markdown:
        write_atomic(a.markdown, text, "report")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
