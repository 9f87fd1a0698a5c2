"""Every benchmark on both bases: the fixed servicer (the paper) and the free-floating one.

Runs CLIK and FIS+CLIK on the paper's scenarios, the random suite and the tumbling envelope
(predictive trajectory, each episode ending at capture), each with

* ``fixed``: the paper's base (``--base fixed``),
* ``free-floating``: thrusters off, the Generalized Jacobian (``--base free-floating``),
* ``free-floating, fixed J``: the ablation, the fixed-base Jacobian and inverse dynamics on
  the free-floating plant (``--base free-floating --jacobian fixed``),

and writes the tables side by side (Markdown) and every run's summary (JSON).

Usage: python benchmarks/bases.py [--n-random 50] [--n-envelope 100] [--seed 0]
       [--out docs/bases.md] [--json docs/bases.json] [--no-envelope-ablation]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import space_capture  # noqa: F401
from space_capture.bench import BenchConfig, bases_table, envelope_table, run_bench, table
from space_capture.envs.envelope import envelope_suite, oracle
from space_capture.envs.generator import random_suite

CONTROLLERS = ["clik", "fis-clik"]
CONFIGS = {  # label: (base, jacobian)
    "fixed": ("fixed", "generalized"),
    "free-floating": ("free-floating", "generalized"),
    "free-floating, fixed J": ("free-floating", "fixed"),
}


def _run(scenarios, label: str, **config) -> list:
    base, jacobian = CONFIGS[label]
    print(f"{label}: {len(scenarios)} scenarios x {len(CONTROLLERS)} controllers", file=sys.stderr)
    # the paper-protocol Lambda, as docs/bases.md was produced (the default is multi_scenario since 0.2)
    return run_bench(
        scenarios,
        CONTROLLERS,
        BenchConfig(base=base, jacobian=jacobian, lambda_path="paper_protocol", **config),
        progress=True,
        stream=sys.stderr,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-random", type=int, default=50)
    ap.add_argument("--n-envelope", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("docs/bases.md"))
    ap.add_argument("--json", type=Path, default=Path("docs/bases.json"))
    ap.add_argument(
        "--no-envelope-ablation",
        action="store_true",
        help="skip the fixed-Jacobian ablation on the envelope (the longest part)",
    )
    args = ap.parse_args()
    cmd = " ".join(["python benchmarks/bases.py", *sys.argv[1:]])
    sets = {
        "paper": (["training", "testing"], {}),
        "random": (random_suite(args.n_random, args.seed), {}),
        "envelope": (envelope_suite(args.n_envelope, args.seed), {"trajectory": "predictive", "until_capture": True}),
    }
    results: dict[str, dict[str, list]] = {}
    for name, (scenarios, config) in sets.items():
        labels = list(CONFIGS)
        if name == "envelope" and args.no_envelope_ablation:
            labels = labels[:2]
        results[name] = {lab: _run(scenarios, lab, **config) for lab in labels}

    verdicts = {s.name: oracle(s).label for s in sets["envelope"][0]}
    md = [
        "# CLIK and FIS+CLIK on both bases",
        "",
        f"Produced by `{cmd}`. `fixed` is the paper's servicer; `free-floating` has its "
        "thrusters off (linear momentum conserved) and uses the Generalized Jacobian; "
        "`free-floating, fixed J` is the ablation: the fixed-base Jacobian and inverse dynamics "
        "on the free-floating plant. J is the median over a suite; *captured* is the env's "
        "capture test (2 cm, 0.05 m/s for 1 s); the drift is the largest distance of the "
        "servicer's centre from its start.",
        "",
    ]
    titles = {
        "paper": "The paper's scenarios (training, testing)",
        "random": f"Random suite ({args.n_random} scenarios, seed {args.seed})",
        "envelope": f"Tumbling envelope ({args.n_envelope} tumbles, seed {args.seed}, "
        "predictive trajectory, ending at capture)",
    }
    for name, by_base in results.items():
        md += [f"## {titles[name]}", "", bases_table(by_base, markdown=True), ""]
    md += [
        "## The paper's scenarios, every run",
        "",
        table([r for rs in results["paper"].values() for r in rs], markdown=True),
        "",
    ]
    md += ["## The envelope by capture window (the oracle's labels), per base", ""]
    for lab, rs in results["envelope"].items():
        md += [f"**{lab}**", "", envelope_table(rs, verdicts, markdown=True), ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(md))
    payload = {
        name: {lab: [r.summary() for r in rs] for lab, rs in by_base.items()} for name, by_base in results.items()
    }
    args.json.write_text(json.dumps(payload, indent=2) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
