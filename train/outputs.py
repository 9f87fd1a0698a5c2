"""What a GA run leaves in its output folder: best.json, fitness.png, best.mp4."""

from __future__ import annotations

import platform
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from space_capture.envs.capture_env import SpaceCaptureEnv


def package_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("space-capture", "mujoco", "gymnasium", "numpy", "pygad", "scikit-fuzzy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:  # pragma: no cover
            out[name] = "not installed"
    return out


def write_best(path: Path, problem, result, settings) -> Path:
    """The best genes as a Lambda-format JSON file with the run's metadata."""
    import json

    from space_capture.controllers.genes import save_lambda
    from space_capture.fileio import write_atomic

    meta = {
        "problem": problem.name,
        "scenario": settings.scenario,
        "extra_scenarios": list(settings.extra_scenarios),
        "seed": settings.seed,
        "settings": asdict(settings),
        "best_J": result.best_J,
        "generations": result.generations,
        "evaluations": result.evaluations,
        "versions": package_versions(),
    }
    if problem.name == "fis-clik":
        return save_lambda(path, result.best_genes, meta=meta)
    payload = {"genes": [float(v) for v in result.best_genes], "gene_names": problem.gene_names, "meta": meta}
    write_atomic(Path(path), json.dumps(payload, indent=2) + "\n")
    return Path(path)


def write_fitness_plot(path: Path, history: list[dict], settings) -> Path:
    from space_capture.plots import _save, plt

    gen = [h["generation"] for h in history]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(gen, [h["best_J"] for h in history], label="best")
    ax.semilogy(gen, [h["mean_J"] for h in history], label="mean", alpha=0.7)
    ax.set(
        xlabel="generation",
        ylabel="J (eq. 34, with penalty)",
        title=f"GA on {settings.scenario}: {settings.problem}, population {settings.population}",
    )
    ax.yaxis.set_major_formatter(_plain_log_formatter(labelOnlyBase=True))
    ax.yaxis.set_minor_formatter(_plain_log_formatter(labelOnlyBase=False))
    ax.legend()
    return _save(fig, path)


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def _plain_log_formatter(labelOnlyBase: bool):
    """matplotlib's log-axis tick labels (the same ticks labelled) as plain text, ``10\u2074``
    and ``2\u00d710\u2074``, instead of mathtext, whose first parse (building its grammar)
    is a fixed cost of every training run's outputs."""
    import math

    import matplotlib.ticker as mticker

    class Formatter(mticker.LogFormatter):
        def _num_to_string(self, x, vmin, vmax):
            exponent = math.floor(math.log10(x) + 1e-9)
            coeff = round(x / 10.0**exponent)
            power = f"10{str(exponent).translate(_SUPERSCRIPT)}"
            return power if coeff == 1 else f"{coeff}\u00d7{power}"

    return Formatter(labelOnlyBase=labelOnlyBase)


def write_video(
    path: Path, problem, genes: np.ndarray, scenario: str, trajectory: str = "direct", until_capture: bool = False
) -> Path:
    import gymnasium as gym

    from space_capture.rollout import rollout
    from space_capture.video import write_mp4

    env = gym.make(
        "SpaceCapture-v0",
        scenario=scenario,
        render_mode="rgb_array",
        render_quality="high",
        terminate_on_capture=until_capture,
    )
    ctrl = problem.make_controller(trajectory, base=cast("SpaceCaptureEnv", env.unwrapped).base)
    problem.apply(ctrl, genes)
    r = rollout(env, ctrl, render=True, catch_errors=True)
    out = write_mp4(r.frames, path, fps=env.unwrapped.metadata["render_fps"])
    env.close()
    return out
