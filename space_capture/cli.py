"""The ``space-capture`` command line: ``render``, ``bench``, ``fis-plot`` and ``train``.

Every subcommand accepts ``--json FILE`` (``-`` for stdout): then stdout holds only JSON,
and tables and progress go to stderr. A command whose stdout is closed early (``| head``)
stops quietly with status 141 (128 + SIGPIPE), as Unix tools do.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from space_capture import fileio
from space_capture.envs.generator import MAX_SUITE  # the most scenarios ``--n`` may draw
from space_capture.errors import OutputError, SpaceCaptureError
from space_capture.fileio import atomic_path, ensure_writable_dir, ensure_writable_file, usable_path, write_atomic

#: bench's controllers when no ``--controller`` is given
DEFAULT_CONTROLLERS = ("clik", "fis-clik")


def _emit_text(text: str, dest: str | None, what: str) -> None:
    """``text`` to the file ``dest``, to stdout for ``-``, nowhere for None."""
    if dest is None:
        return
    if dest == "-":
        sys.stdout.write(text + "\n")
        sys.stdout.flush()  # a closed pipe shows here, inside main (BrokenPipeError), not at exit
    else:
        write_atomic(dest, text + "\n", what)


def _emit_json(payload, dest: str | None) -> None:
    _emit_text(json.dumps(payload, indent=2), dest, "JSON output")


def _check_suite_flags(args, needs: str) -> None:
    """``--n`` in [1, :data:`MAX_SUITE`]; ``--n`` and ``--seed`` only where they choose
    scenarios (``needs``: the flag that makes them count, absent if unset)."""
    if not 1 <= args.n <= MAX_SUITE:
        raise SpaceCaptureError(f"--n {args.n} must be between 1 and {MAX_SUITE}")
    parser = args.parser
    given = [f for f in ("n", "seed") if getattr(args, f) != parser.get_default(f)]
    if given and getattr(args, needs.lstrip("-")) is None:
        flags = " and ".join(f"--{f}" for f in given)
        verb = "choose" if len(given) > 1 else "chooses"
        raise SpaceCaptureError(f"{flags} {verb} the drawn scenarios: give {needs} too")


def _check_distinct_outputs(args, *flags: str) -> None:
    """The output files of ``flags`` (``"json"``, ...) are distinct: at most one goes to
    stdout (``-``), and no two name one file (the second write would replace the first)."""
    seen: dict[str, str] = {}
    for flag in flags:
        value = getattr(args, flag, None)
        if value is None:
            continue
        key = "-" if value == "-" else os.path.realpath(usable_path(value, f"--{flag}"))
        if key in seen:
            first = f"--{seen[key]}"
            if key == "-":
                raise SpaceCaptureError(f"{first} - and --{flag} - both write to stdout: give one of them a file")
            raise SpaceCaptureError(f"{first} and --{flag} both write {value!r}: give them different files")
        seen[key] = flag


def _check_output(path, what: str, suffixes: tuple[str, ...] = ()) -> None:
    """Refuse an output file before any work is done: a directory, a wrong extension, or a
    folder that cannot be made or written in (read-only, full, not a folder)."""
    if path is None or path == "-":
        return
    p = usable_path(path, what)
    if p.is_dir():
        raise SpaceCaptureError(f"{what} {str(p)!r} is a directory; give a file name")
    if suffixes and p.suffix.lower() not in suffixes:
        raise SpaceCaptureError(f"{what} {str(p)!r} must end in {' or '.join(suffixes)}")
    try:
        fileio.make_dirs(p.parent)
    except OSError as exc:
        raise SpaceCaptureError(f"{what} {str(p)!r}: cannot create its folder ({exc.strerror})") from None
    ensure_writable_file(p, what)


def _check_output_dir(path, what: str) -> None:
    """Refuse an output folder that cannot be made or written in, before any work is done."""
    if path is not None:
        ensure_writable_dir(path, what)


def _write_all(writes, failed: list[str]) -> None:
    """Attempt every write even when one fails, so that one full or read-only path loses
    no other result; then raise the first failure (one line) if any write failed."""
    for write in writes:
        try:
            write()
        except OutputError as exc:
            failed.append(str(exc))
    if failed:
        more = f" (and {len(failed) - 1} more output(s) not written)" if len(failed) > 1 else ""
        raise OutputError(failed[0] + more)


def _check_size(width: int, height: int) -> None:
    for key, v in (("--width", width), ("--height", height)):
        if not 16 <= v <= 8192:
            raise SpaceCaptureError(f"{key} {v} must be between 16 and 8192 pixels")


def _log(args) -> Callable[..., None]:
    to_stdout = "-" in (getattr(args, "json", None), getattr(args, "markdown", None))
    stream = sys.stderr if to_stdout else sys.stdout
    return lambda *a: print(*a, file=stream)


#: The most memory one episode's frames may take [bytes] (``render`` keeps them for the
#: snapshot, ``bench --video`` until the episode's MP4 is written).
MAX_FRAME_BYTES = 4 * 2**30


def _check_frames(width: int, height: int, scenario) -> None:
    """An episode's frames of ``width`` x ``height`` pixels fit in :data:`MAX_FRAME_BYTES`."""
    frames, size = scenario.n_steps + 1, width * height * 3
    if size * frames > MAX_FRAME_BYTES:
        raise SpaceCaptureError(
            f"--width {width} --height {height}: {frames} frames of the scenario {scenario.name!r} "
            f"would take {size * frames / 2**30:.1f} GiB of memory, at most {MAX_FRAME_BYTES / 2**30:.0f}; "
            "render smaller frames or a shorter scenario"
        )


def cmd_render(args) -> int:
    import gymnasium as gym

    from space_capture.controllers import make_controller
    from space_capture.rollout import rollout
    from space_capture.video import encoded_size, write_mp4

    _check_size(args.width, args.height)
    _check_output(args.out, "--out", (".mp4",))
    _check_output(args.snapshot, "--snapshot", (".png", ".jpg", ".jpeg"))
    _check_output(args.json, "--json")
    _check_distinct_outputs(args, "out", "snapshot", "json")
    if not (math.isfinite(args.snapshot_at) and 0.0 <= args.snapshot_at <= 1.0):
        raise SpaceCaptureError(f"--snapshot-at {args.snapshot_at} must be in [0, 1]")
    if args.snapshot is None and args.snapshot_at != args.parser.get_default("snapshot_at"):
        raise SpaceCaptureError("--snapshot-at places the snapshot: give --snapshot FILE too")
    _check_lambda_files(args, [args.controller])
    from space_capture.envs import load_scenario

    scenario = load_scenario(args.scenario)
    _check_frames(args.width, args.height, scenario)  # the frames stay in memory for the snapshot
    env = gym.make(
        "SpaceCapture-v0",
        scenario=scenario,
        render_mode="rgb_array",
        width=args.width,
        height=args.height,
        camera_name=args.camera,
        terminate_on_capture=args.until_capture,
        render_quality=args.quality,
        **({"base": args.base} if args.base else {}),
    )
    ctrl = make_controller(
        args.controller,
        lambda_path=args.lambda_path,
        trajectory=args.trajectory,
        base=env.unwrapped.base,  # type: ignore[attr-defined]  # a SpaceCaptureEnv
        jacobian=args.jacobian,
    )
    try:
        result = rollout(env, ctrl, render=True)
        path = write_mp4(result.frames, args.out, fps=env.unwrapped.metadata["render_fps"])
    finally:
        env.close()
    if args.snapshot:
        import imageio.v2 as imageio

        k = min(int(len(result.frames) * args.snapshot_at), len(result.frames) - 1)
        with atomic_path(args.snapshot, "snapshot") as tmp:
            imageio.imwrite(tmp, result.frames[k])
    log = _log(args)
    w, h = encoded_size(args.width, args.height)
    size = f"{w}x{h}" if (w, h) == (args.width, args.height) else f"{args.width}x{args.height} padded to {w}x{h}"
    log(
        f"wrote {path} ({len(result.frames)} frames, {size}); "
        f"J = {result.J:.4f}, final error = {result.final_error_m:.4f} m"
    )
    _emit_json(dict(result.summary(), video=str(path), frames=len(result.frames)), args.json)
    return 0


def _check_lambda_files(args, controllers: list[str]) -> None:
    """Load ``--lambda`` and ``--clik-weights`` (files or shipped names) before any episode,
    and refuse one that none of ``controllers`` would read (fis-clik's and clik-tuned's)."""
    from space_capture.controllers.genes import load_clik_weights, load_lambda

    for flag, key, owner, load in (
        ("--lambda", "lambda_path", "fis-clik", load_lambda),
        ("--clik-weights", "clik_weights", "clik-tuned", load_clik_weights),
    ):
        value = getattr(args, key, None)
        if value is None:
            continue
        if owner not in controllers:
            raise SpaceCaptureError(f"{flag} {value!r} is read by {owner} only: add --controller {owner}")
        load(value)


def _check_controllers(names: list[str]) -> None:
    """Each controller once (a repeated one would run its episodes twice)."""
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise SpaceCaptureError(f"--controller {', '.join(repeated)} given more than once")


def cmd_bench(args) -> int:
    from space_capture.bench import BenchConfig, envelope_table, run_bench, suite_table, table
    from space_capture.envs.envelope import envelope_suite, oracle
    from space_capture.envs.generator import random_suite

    _check_distinct_outputs(args, "json", "markdown")
    _check_suite_flags(args, "--suite")
    log = _log(args)
    _check_size(args.width, args.height)
    _check_output(args.markdown, "--markdown")
    _check_output(args.json, "--json")
    _check_output_dir(args.plots, "--plots")
    _check_output_dir(args.video, "--video")
    _check_controllers(args.controller or [])
    _check_lambda_files(args, args.controller or list(DEFAULT_CONTROLLERS))
    scenarios = list(args.scenario or [])
    if args.suite == "random":
        scenarios += random_suite(args.n, args.seed)
    elif args.suite == "envelope":
        scenarios += envelope_suite(args.n, args.seed)
    elif args.suite is not None:
        raise SpaceCaptureError(f"--suite {args.suite!r}: choose 'random' or 'envelope'")
    if not scenarios:
        scenarios = ["training", "testing"]
    if args.video is not None:  # one episode's frames are kept until its MP4 is written
        from space_capture.envs import load_scenario

        for s in scenarios:
            _check_frames(args.width, args.height, load_scenario(s))
    config = BenchConfig(
        lambda_path=args.lambda_path,
        weights_path=args.clik_weights,
        plots_dir=args.plots,
        video_dir=args.video,
        width=args.width,
        height=args.height,
        render_quality=args.quality,
        trajectory=args.trajectory,
        until_capture=args.until_capture,
        timelines_only=args.suite == "envelope",
        base=args.base,
        jacobian=args.jacobian,
    )
    failed: list[str] = []  # figures and videos that could not be written: reported at the end
    results = run_bench(
        scenarios,
        args.controller or list(DEFAULT_CONTROLLERS),
        config,
        progress=not args.no_progress,
        stream=sys.stderr,
        output_errors=failed,
    )
    if args.suite == "envelope":
        verdicts = {s.name: oracle(s) for s in scenarios if not isinstance(s, str)}
        labels = {k: v.label for k, v in verdicts.items()}
        env_results = [r for r in results if r.scenario in labels]
        others = [r for r in results if r.scenario not in labels]
        text = envelope_table(env_results, labels)
        log(text if not others else table(others) + "\n\n" + text)
        from space_capture.plots import plot_envelope

        _write_all(
            [
                lambda: _emit_json([dict(r.summary(), window=labels.get(r.scenario)) for r in results], args.json),
                lambda: _emit_text(envelope_table(env_results, labels, markdown=True), args.markdown, "Markdown table"),
                lambda: (
                    args.plots is not None and plot_envelope(env_results, verdicts, Path(args.plots) / "envelope.png")
                ),
            ],
            failed,
        )
        return 0
    text = table(results)
    if args.suite:
        text = (
            suite_table(results)
            if not args.scenario
            else text + "\n\n" + suite_table([r for r in results if r.scenario.startswith("random-")])
        )
    log(text)
    md = table(results, markdown=True) if not args.suite else suite_table(results, markdown=True)
    _write_all(
        [
            lambda: _emit_json([r.summary() for r in results], args.json),
            lambda: _emit_text(md, args.markdown, "Markdown table"),
        ],
        failed,
    )
    return 0


def cmd_fis_plot(args) -> int:
    from space_capture.controllers import default_lambda, load_lambda
    from space_capture.plots import plot_fis

    _check_output(args.out, "--out", (".png", ".pdf", ".svg", ".jpg"))
    _check_output(args.json, "--json")
    _check_distinct_outputs(args, "out", "json")
    lam = load_lambda(args.lambda_file)[0] if args.lambda_file is not None else default_lambda()
    path = plot_fis(lam, Path(args.out))
    _log(args)(f"wrote {path}")
    _emit_json({"figure": str(path)}, args.json)
    return 0


def _add_quality(parser) -> None:
    parser.add_argument(
        "--quality",
        default="high",
        choices=("fast", "high"),
        help="video quality: high (shadows and reflections, the default) or fast",
    )


_LAMBDA_HELP = (
    "Lambda JSON or shipped name for fis-clik: default (= multi_scenario), paper_protocol "
    "(the paper's GA run, the README's paper table), multi_scenario, hand_designed, envelope "
    "(trained on envelope tumbles with the predictive trajectory)"
)

#: train flags that a checkpoint fixes (each names its GASettings field)
_RUN_FLAGS = (
    "problem",
    "generations",
    "population",
    "elitism",
    "tournament_size",
    "crossover_probability",
    "mutation_probability",
    "seed",
    "trajectory",
    "base",
    "until_capture",
)


def _refuse_contradicting_flags(args, settings) -> None:
    """``--resume`` continues the checkpointed run: a flag given with another value than the
    checkpoint's is an error rather than silently ignored."""
    parser = args.parser
    bad = [
        f"--{flag.replace('_', '-')} {getattr(args, flag)!r} (checkpoint: {getattr(settings, flag)!r})"
        for flag in _RUN_FLAGS
        if getattr(args, flag) != parser.get_default(flag) and getattr(args, flag) != getattr(settings, flag)
    ]
    if args.scenario and list(args.scenario) != [settings.scenario, *settings.extra_scenarios]:
        bad.append(f"--scenario {args.scenario!r} (checkpoint: {[settings.scenario, *settings.extra_scenarios]!r})")
    if bad:
        raise SpaceCaptureError(f"--resume {args.resume}: flags contradict the checkpoint: " + "; ".join(bad))


def cmd_train(args) -> int:
    import logging

    from space_capture.train import GASettings, Trainer
    from space_capture.train.ga import MAX_WORKERS

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    log = _log(args)
    if not 1 <= args.workers <= MAX_WORKERS:
        raise SpaceCaptureError(f"--workers {args.workers} must be in [1, {MAX_WORKERS}] (1 = serial)")
    if not (math.isfinite(args.dask_timeout) and args.dask_timeout > 0):
        raise SpaceCaptureError(f"--dask-timeout {args.dask_timeout} must be a positive number of seconds")
    _check_output(args.json, "--json")  # before the run, not after it
    common = dict(
        workers=args.workers,
        dask=args.dask,
        dask_timeout=args.dask_timeout,
        progress=not args.no_progress,
        video=not args.no_video,
        stream=sys.stderr,
    )
    if args.resume:
        if args.out is not None and Path(args.out).resolve() != Path(args.resume).resolve():
            raise SpaceCaptureError(
                f"--resume {args.resume} --out {args.out}: a resumed run writes into its own folder; drop --out"
            )
        trainer = Trainer.resume(args.resume, **common)
        _refuse_contradicting_flags(args, trainer.settings)
        ensure_writable_dir(args.resume, "--resume")
        log(f"resuming {args.resume} at generation {trainer.generation}/{trainer.settings.generations}")
    else:
        if args.out is None:
            raise SpaceCaptureError("train needs --out DIR (or --resume DIR)")
        scenarios = args.scenario or ["training"]  # the Trainer loads each before any evaluation
        _check_output(Path(args.out) / "best.json", "--out")
        settings = GASettings(
            problem=args.problem,
            scenario=scenarios[0],
            extra_scenarios=tuple(scenarios[1:]),
            population=args.population,
            generations=args.generations,
            seed=args.seed,
            crossover_probability=args.crossover_probability,
            mutation_probability=args.mutation_probability,
            elitism=args.elitism,
            tournament_size=args.tournament_size,
            trajectory=args.trajectory,
            base=args.base or "fixed",
            until_capture=args.until_capture,
        )
        if (usable_path(args.out, "--out") / "checkpoint.json").exists():
            raise SpaceCaptureError(f"{args.out} already holds a checkpoint: use --resume {args.out} or another --out")
        trainer = Trainer(settings, args.out, **common)
    result = trainer.run()
    status = "interrupted" if result.interrupted else "done"
    log(
        f"{status}: generation {result.generations}/{trainer.settings.generations}, best J = "
        f"{result.best_J:.4f}, {result.evaluations} evaluations, {result.wall_time_s:.1f} s; "
        f"outputs in {trainer.out}"
    )
    _emit_json(
        {
            "status": status,
            "generations": result.generations,
            "best_J": result.best_J,
            "evaluations": result.evaluations,
            "wall_time_s": result.wall_time_s,
            "best": str(trainer.out / "best.json"),
            "genes": None if result.best_genes is None else result.best_genes.tolist(),
        },
        args.json,
    )
    return 130 if result.interrupted else 0


def cmd_scenarios(args) -> int:
    from space_capture.envs.envelope import envelope_scenario
    from space_capture.envs.generator import iter_suite, random_scenario
    from space_capture.envs.scenario import shipped_scenarios

    log = _log(args)
    _check_suite_flags(args, "--out")
    _check_output(args.json, "--json")
    if args.out is None:
        if args.suite != args.parser.get_default("suite"):
            raise SpaceCaptureError("--suite chooses the scenarios to write: give --out DIR too")
        log("shipped scenarios: " + ", ".join(shipped_scenarios()))
        _emit_json({"shipped": shipped_scenarios()}, args.json)
        return 0
    out = usable_path(args.out, "--out")
    if out.exists() and not out.is_dir():
        raise SpaceCaptureError(f"--out {str(out)!r} is a file; scenarios writes into a folder")
    try:
        fileio.make_dirs(out)
    except OSError as exc:
        raise SpaceCaptureError(f"--out {str(out)!r}: cannot create the folder ({exc.strerror})") from None
    ensure_writable_dir(out, "--out")
    from tqdm.auto import tqdm

    envelope = args.suite == "envelope"
    draw = envelope_scenario if envelope else random_scenario
    drawn = iter_suite(f"{args.suite}_suite", draw, args.suite, args.n, args.seed, {})
    paths = []
    # each file written as its scenario is drawn: an interrupted run keeps those before
    progress = tqdm(drawn, total=args.n, desc="scenarios", unit="scenario", file=sys.stderr, disable=args.n < 100)
    for s in progress:
        path = out / f"{s.name}.toml"
        write_atomic(path, s.to_toml(), "scenario file")
        paths.append(str(path))
    log(f"wrote {len(paths)} {args.suite} scenarios (seed {args.seed}) to {out}")
    _emit_json({"written": paths}, args.json)
    return 0


def _add_trajectory(parser) -> None:
    from space_capture.controllers.trajectory import TRAJECTORIES

    parser.add_argument(
        "--trajectory",
        default="direct",
        choices=TRAJECTORIES,
        help="the CLIK family's reference: the paper's (direct) or the capture planner",
    )


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line (exit status 2), without the usage block."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _path(text: str) -> str:
    """A path argument: any name but the empty one, which names no file (``Path("")`` is
    the working directory)."""
    if text == "":
        raise argparse.ArgumentTypeError("'' is an empty path: name a file or folder")
    return text


def _dir_path(text: str) -> Path:
    return Path(_path(text))


def _add_base(parser, jacobian: bool = True) -> None:
    from space_capture.controllers.generalized import JACOBIANS
    from space_capture.envs.floating import BASES

    parser.add_argument(
        "--base",
        default=None,
        choices=BASES,
        help="the servicer's base: fixed (the paper) or free-floating (thrusters off, "
        "momentum conserved); default: the scenario's [servicer] base",
    )
    if jacobian:
        parser.add_argument(
            "--jacobian",
            default="generalized",
            choices=JACOBIANS,
            help="on the free-floating base: the Generalized Jacobian, or the fixed-base one (the ablation)",
        )


def build_parser() -> argparse.ArgumentParser:
    from space_capture import __version__
    from space_capture.train.backends import DASK_TIMEOUT_S

    p = _Parser(prog="space-capture", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"space-capture {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="write an MP4 of one episode")
    r.add_argument("--scenario", type=_path, default="training", help="shipped name or TOML path")
    r.add_argument("--out", type=_path, default="capture.mp4", help="output MP4 path")
    r.add_argument("--controller", default="zero", help="zero, clik or fis-clik")
    r.add_argument("--lambda", type=_path, dest="lambda_path", default=None, help=_LAMBDA_HELP)
    r.add_argument("--width", type=int, default=640)
    r.add_argument("--height", type=int, default=480)
    r.add_argument("--camera", default="overview", help="MJCF camera name")
    _add_quality(r)
    _add_trajectory(r)
    _add_base(r)
    r.add_argument("--until-capture", action="store_true", help="end the episode at capture")
    r.add_argument("--snapshot", type=_path, default=None, help="also write one frame as PNG")
    r.add_argument("--snapshot-at", type=float, default=0.8, help="its place in the episode (0-1)")
    r.add_argument("--json", type=_path, default=None, help="write a JSON summary to FILE ('-' = stdout)")
    r.set_defaults(func=cmd_render, parser=r)

    b = sub.add_parser("bench", help="compare controllers on scenarios (the paper's benchmark)")
    b.add_argument("--scenario", type=_path, action="append", help="shipped name or TOML path (repeatable)")
    b.add_argument("--controller", action="append", help="zero, clik, clik-tuned, fis-clik (repeatable)")
    b.add_argument(
        "--suite",
        default=None,
        help="'random': feasible scenarios from the seeded generator; 'envelope': "
        "unfiltered 30 s tumbles labelled by the capture-window oracle",
    )
    b.add_argument("--n", type=int, default=50, help=f"number of scenarios --suite draws (1 to {MAX_SUITE})")
    b.add_argument("--seed", type=int, default=0, help="seed of the --suite")
    _add_trajectory(b)
    _add_base(b)
    b.add_argument("--until-capture", action="store_true", help="end each episode at capture")
    b.add_argument("--lambda", type=_path, dest="lambda_path", default=None, help=_LAMBDA_HELP)
    b.add_argument(
        "--clik-weights",
        type=_path,
        default=None,
        help="weights JSON or shipped name for clik-tuned (default: clik_tuned)",
    )
    b.add_argument("--plots", type=_dir_path, default=None, help="write figures to DIR")
    b.add_argument("--video", type=_dir_path, default=None, help="write one MP4 per run to DIR")
    b.add_argument("--width", type=int, default=640)
    b.add_argument("--height", type=int, default=480)
    _add_quality(b)
    b.add_argument("--markdown", type=_path, default=None, help="write the table as Markdown to FILE ('-' = stdout)")
    b.add_argument("--json", type=_path, default=None, help="write the results to FILE ('-' = stdout)")
    b.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    b.set_defaults(func=cmd_bench, parser=b)

    f = sub.add_parser("fis-plot", help="plot the MFs and rules of a Lambda")
    f.add_argument("lambda_file", type=_path, nargs="?", default=None, help=_LAMBDA_HELP)
    f.add_argument("--out", type=_path, default="fis.png", help="output PNG")
    f.add_argument("--json", type=_path, default=None, help="write a JSON summary to FILE ('-' = stdout)")
    f.set_defaults(func=cmd_fis_plot)

    t = sub.add_parser("train", help="tune Lambda (or CLIK's weights) with the paper's GA")
    t.add_argument(
        "--scenario",
        type=_path,
        action="append",
        default=None,
        help="shipped name or TOML path (default training); repeat to sum J over several",
    )
    t.add_argument("--problem", default="fis-clik", help="fis-clik (Lambda) or clik-weights")
    _add_trajectory(t)
    t.add_argument(
        "--base",
        default=None,
        choices=("fixed", "free-floating"),
        help="the servicer's base: fixed (the paper, the default) or free-floating",
    )
    t.add_argument("--until-capture", action="store_true", help="end each episode at capture: J is the effort up to it")
    t.add_argument("--generations", type=int, default=100)
    t.add_argument("--population", type=int, default=20)
    t.add_argument("--elitism", type=int, default=2)
    t.add_argument("--tournament-size", type=int, default=4)
    t.add_argument("--crossover-probability", type=float, default=0.8)
    t.add_argument("--mutation-probability", type=float, default=0.1)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--workers", type=int, default=2, help="1 = serial, N = local process pool")
    t.add_argument("--dask", default=None, help="scheduler address, or 'local' for a LocalCluster")
    t.add_argument(
        "--dask-timeout",
        type=float,
        default=DASK_TIMEOUT_S,
        help=f"seconds to wait for the --dask scheduler (default {DASK_TIMEOUT_S:g})",
    )
    t.add_argument("--out", type=_path, default=None, help="output folder")
    t.add_argument("--resume", type=_path, default=None, help="continue the run checkpointed in DIR")
    t.add_argument("--no-video", action="store_true", help="skip best.mp4")
    t.add_argument("--no-progress", action="store_true")
    t.add_argument("--json", type=_path, default=None, help="write a JSON summary to FILE ('-' = stdout)")
    t.set_defaults(func=cmd_train, parser=t)

    c = sub.add_parser("scenarios", help="list shipped scenarios or write random ones as TOML")
    c.add_argument("--n", type=int, default=5, help=f"number of scenarios to write with --out (1 to {MAX_SUITE})")
    c.add_argument("--seed", type=int, default=0, help="seed of the random suite")
    c.add_argument("--out", type=_path, default=None, help="write <suite>-<seed>-<i>.toml files to DIR")
    c.add_argument(
        "--suite",
        default="random",
        choices=("random", "envelope"),
        help="the seeded generator: feasible random scenarios or envelope tumbles",
    )
    c.add_argument("--json", type=_path, default=None, help="write a JSON summary to FILE ('-' = stdout)")
    c.set_defaults(func=cmd_scenarios, parser=c)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    fileio.keep_made()
    try:
        return int(args.func(args) or 0)
    except SpaceCaptureError as exc:
        fileio.remove_empty_made()  # the output folders its refusal left empty
        print(f"space-capture {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"space-capture {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout left (``| head``): stop quietly, as Unix tools do
        _detach_stdout()
        return 128 + signal.SIGPIPE
    finally:
        fileio.keep_made()


def _detach_stdout() -> None:
    """Point stdout at the null device, so that the interpreter's last flush of what is
    left in its buffer meets no closed pipe (which Python reports as an ignored error)."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (OSError, ValueError):  # no stdout file descriptor to replace
        pass


def run() -> None:
    """The ``space-capture`` command: :func:`main`, then the exit with its status. A Ctrl-C
    while the parser loads the package is the one-line interruption (status 130), and once
    the command is done a further Ctrl-C is ignored while the interpreter shuts down: Python
    puts SIGINT back to the system's default late in its shutdown, and a Ctrl-C then killed
    the process (status -2) instead of letting it exit with its own status."""
    try:
        code = main()
    except KeyboardInterrupt:  # before main's own handling (the parser's imports)
        print("space-capture: interrupted", file=sys.stderr)
        code = 130
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
