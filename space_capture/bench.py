"""The CLIK vs FIS+CLIK benchmark: scenarios x controllers, tables, plots and videos."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np

from space_capture.controllers import make_controller
from space_capture.envs.capture_env import SpaceCaptureEnv
from space_capture.envs.scenario import Scenario, load_scenario
from space_capture.errors import OutputError, ScenarioError
from space_capture.rollout import RolloutResult, rollout

#: The paper's reported J (Results and Discussion) for its two scenarios.
PAPER_J = {
    ("training", "clik"): 29106.5190,
    ("training", "fis-clik"): 27317.0636,
    ("testing", "clik"): 23912.2731,
    ("testing", "fis-clik"): 23599.8533,
}


@dataclass(frozen=True)
class BenchConfig:
    lambda_path: str | None = None
    weights_path: str | None = None
    plots_dir: Path | None = None
    video_dir: Path | None = None
    width: int = 640
    height: int = 480
    camera: str = "overview"
    render_quality: str = "high"  # the videos' quality (--quality; the env's default is "fast")
    success_tolerance: float = 0.02
    trajectory: str = "direct"  # the CLIK family's reference (--trajectory)
    until_capture: bool = False  # end each episode at capture (--until-capture)
    timelines_only: bool = False  # per-run figures: the capture timeline alone (large suites)
    base: str | None = None  # the servicer's base (--base); None = each scenario's own
    jacobian: str = "generalized"  # the CLIK family's Jacobian on the free-floating base (--jacobian)


def run_bench(
    scenarios: list[Scenario | str],
    controllers: list[str],
    config: BenchConfig,
    progress: bool = True,
    stream=None,
    output_errors: list[str] | None = None,
) -> list[RolloutResult]:
    """Run every controller on every scenario; write plots and videos if asked.

    A figure or video that cannot be written (:class:`OutputError`) stops the bench, unless
    ``output_errors`` is given: then its message is appended there and the runs go on, so
    that no result is lost to one full or read-only folder."""

    def save(write, *args, **kwargs) -> None:
        try:
            write(*args, **kwargs)
        except OutputError as exc:
            if output_errors is None:
                raise
            output_errors.append(str(exc))

    from tqdm.auto import tqdm

    from space_capture import plots
    from space_capture.video import write_mp4

    suite = [load_scenario(s) for s in scenarios]
    seen: dict[str, str] = {}
    for s in suite:  # rows, figures and the dJ column are keyed by the name
        if s.name in seen:
            raise ScenarioError(
                f"{s.source}: key 'name' = {s.name!r}: already used by {seen[s.name]}; "
                "scenarios in one bench need distinct names"
            )
        seen[s.name] = s.source
    if config.plots_dir is not None or config.video_dir is not None:
        stems: dict[str, Any] = {}
        for s in suite:  # figures and videos are named by the name made safe for a file name
            other = stems.setdefault(_safe(s.name), s)
            if other is not s:
                raise ScenarioError(
                    f"{s.source}: key 'name' = {s.name!r}: its figures and videos would overwrite those of "
                    f"{other.name!r} ({other.source}), both named {_safe(s.name)!r}; rename one"
                )
    for name in controllers:  # an unknown controller or a bad Lambda file stops it before any episode
        make_controller(
            name, lambda_path=config.lambda_path, weights_path=config.weights_path, trajectory=config.trajectory
        )
    results: list[RolloutResult] = []
    video_dir = config.video_dir
    render = video_dir is not None
    env: gym.Env | None = None
    bar = tqdm(total=len(suite) * len(controllers), disable=not progress, file=stream, desc="bench", unit="episode")
    for scenario in suite:
        base = config.base or scenario.base
        if (
            env is None
            or cast(SpaceCaptureEnv, env.unwrapped).scenario.control_dt != scenario.control_dt
            or cast(SpaceCaptureEnv, env.unwrapped).base != base
        ):
            if env is not None:
                env.close()
            # a --base given (fixed too) overrides the scenario's; else the scenario's, unnamed
            # for the fixed base (the paper's runs as they were)
            base_kwargs: dict[str, Any] = {"base": base} if config.base or base != "fixed" else {}
            env = gym.make(
                "SpaceCapture-v0",
                scenario=scenario,
                render_mode="rgb_array" if render else None,
                width=config.width,
                height=config.height,
                camera_name=config.camera,
                render_quality=config.render_quality,
                terminate_on_capture=config.until_capture,
                **base_kwargs,
            )
        per_scenario = []
        for name in controllers:
            ctrl = make_controller(
                name,
                lambda_path=config.lambda_path,
                weights_path=config.weights_path,
                trajectory=config.trajectory,
                base=base,
                jacobian=config.jacobian,
            )
            r = rollout(
                env,
                ctrl,
                scenario=scenario,
                render=render,
                catch_errors=True,
                success_tolerance=config.success_tolerance,
            )
            tag = f"{_safe(scenario.name)}_{_safe(ctrl.name)}"
            if config.trajectory != "direct":
                tag += f"_{config.trajectory}"
            if base != "fixed":
                tag += f"_{base}"
            if video_dir is not None:
                save(write_mp4, r.frames, Path(video_dir) / f"{tag}.mp4", fps=env.unwrapped.metadata["render_fps"])
            if config.plots_dir is not None:
                d = Path(config.plots_dir)
                if not config.timelines_only:
                    save(plots.plot_motion, r, d / f"motion_{tag}.png")
                    save(plots.plot_states, r, d / f"states_{tag}.png")
                    save(plots.plot_torques, r, d / f"torques_{tag}.png")
                if r.phase and r.phase[0] != "direct":
                    save(plots.plot_capture_timeline, r, d / f"timeline_{tag}.png")
                if r.base_pos is not None:
                    save(plots.plot_base_drift, r, d / f"base_{tag}.png")
            per_scenario.append(r)
            bar.set_postfix_str(f"{scenario.name}/{name} J={r.J:.0f}")
            bar.update()
        if config.plots_dir is not None and not config.timelines_only:
            save(plots.plot_errors, per_scenario, Path(config.plots_dir) / f"error_{_safe(scenario.name)}.png")
        results.extend(per_scenario)
    bar.close()
    if env is not None:
        env.close()
    return results


def envelope_table(results: list[RolloutResult], labels: dict[str, str], markdown: bool = False) -> str:
    """Per controller on the envelope suite: captures of the tumbles with a clear window,
    failures over all tumbles, median capture time and J (``labels``: the oracle's verdicts)."""
    head = [
        "controller",
        "trajectory",
        "tumbles",
        "clear / marginal / none",
        "captured (clear)",
        "captured (marginal)",
        "collided",
        "limit",
        "diverged",
        "median capture [s]",
        "J median",
    ]
    rows = []
    counts = [sum(v == lab for v in labels.values()) for lab in ("clear", "marginal", "none")]
    for name in dict.fromkeys(r.controller for r in results):
        rs = [r for r in results if r.controller == name]
        cells = []
        for lab in ("clear", "marginal"):
            sub = [r for r in rs if labels[r.scenario] == lab]
            got = sum(r.captured for r in sub)
            cells.append(f"{got}/{len(sub)} ({100 * got / len(sub):.1f} %)" if sub else "0/0")
        times = [r.capture_time_s for r in rs if r.captured and r.capture_time_s is not None]
        rows.append(
            [
                name,
                rs[0].trajectory,
                str(len(rs)),
                " / ".join(map(str, counts)),
                *cells,
                str(sum(r.collided for r in rs)),
                str(sum(r.joint_limit_violated for r in rs)),
                str(sum(r.diverged for r in rs)),
                f"{np.median(times):.1f}" if times else "-",
                f"{np.median([r.J for r in rs]):.1f}",
            ]
        )
    return _format(head, rows, markdown)


#: the longest part of an output file name taken from a name as it is [characters]
MAX_NAME = 80


def _safe(name: str) -> str:
    """``name`` for a file name: letters, digits, ``-`` and ``_``; a longer one cut to
    :data:`MAX_NAME` characters and told apart by a digest of the whole name."""
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
    if len(safe) <= MAX_NAME:
        return safe
    return f"{safe[:MAX_NAME]}-{hashlib.sha1(name.encode('utf-8', 'surrogatepass')).hexdigest()[:10]}"


def table(results: list[RolloutResult], markdown: bool = False) -> str:
    """One row per run: J, its change against CLIK on the same scenario, errors, flags."""
    base = {(r.scenario, r.base): r.J for r in results if r.controller == "clik"}
    head = [
        "scenario",
        "controller",
        "J",
        "dJ vs clik",
        "paper J",
        "final err [m]",
        "max err last 1 s [m]",
        "min clearance [m]",
        "peak torque [N m]",
        "violation",
        "success",
    ]
    rows = []
    for r in results:
        paper = PAPER_J.get((r.scenario, r.controller)) if r.base == "fixed" else None
        flags = (
            ",".join(
                f
                for f, on in (("collided", r.collided), ("limit", r.joint_limit_violated), ("diverged", r.diverged))
                if on
            )
            or "none"
        )
        dj = (
            f"{100 * (r.J / base[r.scenario, r.base] - 1):+.2f} %"
            if base.get((r.scenario, r.base), 0.0) > 0 and r.controller != "clik"
            else ""
        )
        rows.append(
            [
                r.scenario,
                r.controller,
                f"{r.J:.1f}",
                dj,
                f"{paper:.1f}" if paper else "",
                f"{r.final_error_m:.4f}",
                f"{r.max_error_last_1s_m:.4f}",
                f"{r.min_clearance_m:.3f}",
                f"{np.abs(r.tau).max():.1f}" if len(r.tau) else "",
                flags,
                "yes" if r.success else "no",
            ]
        )
    if any(r.base != "fixed" for r in results):  # the paper's tables stay as they were
        head = [*head, "base", "base drift [m]"]
        for row, r in zip(rows, results, strict=True):
            row += [r.base, f"{r.base_drift_m:.3f}"]
    if any(r.trajectory != "direct" for r in results):  # the paper's tables stay as they were
        head = [*head, "trajectory", "captured", "capture time [s]"]
        for row, r in zip(rows, results, strict=True):
            row += [r.trajectory, "yes" if r.captured else "no", f"{r.capture_time_s:.1f}" if r.captured else ""]
    return _format(head, rows, markdown)


def suite_table(results: list[RolloutResult], markdown: bool = False) -> str:
    """Per controller: success rate and J's median and IQR over a suite."""
    head = ["controller", "runs", "success", "J median", "J IQR (25-75 %)", "collided", "limit", "diverged"]
    rows = []
    for name in dict.fromkeys(r.controller for r in results):
        rs = [r for r in results if r.controller == name]
        J = np.array([r.J for r in rs])
        q25, q50, q75 = np.percentile(J, [25, 50, 75])
        rows.append(
            [
                name,
                str(len(rs)),
                f"{100 * np.mean([r.success for r in rs]):.0f} %",
                f"{q50:.1f}",
                f"{q25:.1f}-{q75:.1f}",
                str(sum(r.collided for r in rs)),
                str(sum(r.joint_limit_violated for r in rs)),
                str(sum(r.diverged for r in rs)),
            ]
        )
    return _format(head, rows, markdown)


def _cell(text: str) -> str:
    """A Markdown table cell: ``|`` escaped and line breaks as spaces (scenario names are free text)."""
    return " ".join(text.split()).replace("|", "\\|")


def _format(head, rows, markdown: bool) -> str:
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        return "\n".join(lines + ["| " + " | ".join(map(_cell, r)) + " |" for r in rows])
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths))] + [fmt.format(*r) for r in rows])


def bases_table(by_base: dict[str, list[RolloutResult]], markdown: bool = False) -> str:
    """Runs of the same scenarios and controllers on each base, side by side: per controller
    and scenario set, J (the median over a suite), captures, collisions and the base's drift.

    ``by_base`` maps a label (e.g. ``"fixed"``, ``"free-floating"``) to that base's results."""
    labels = list(by_base)
    head = ["scenarios", "controller"]
    for lab in labels:
        head += [f"J ({lab})", f"captured ({lab})", f"collided ({lab})", f"max base drift [m] ({lab})"]
    groups: dict[tuple[str, str], dict[str, list[RolloutResult]]] = {}
    for lab, results in by_base.items():
        for r in results:
            group = r.scenario.rsplit("-", 1)[0] if r.scenario[-1].isdigit() else r.scenario
            ctrl = r.controller.removesuffix("-fixed-jacobian")
            groups.setdefault((group, ctrl), {}).setdefault(lab, []).append(r)
    rows = []
    for (group, ctrl), cells in groups.items():
        row = [group, ctrl]
        for lab in labels:
            rs = cells.get(lab, [])
            if not rs:
                row += ["", "", "", ""]
                continue
            J = np.median([r.J for r in rs])
            row += [
                f"{J:.1f}",
                f"{sum(r.captured for r in rs)}/{len(rs)}",
                str(sum(r.collided for r in rs)),
                f"{max(r.base_drift_m for r in rs):.3f}",
            ]
        rows.append(row)
    return _format(head, rows, markdown)
