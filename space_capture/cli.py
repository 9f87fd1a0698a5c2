"""The ``space-capture`` command line: ``render``, ``bench``, ``fis-plot`` and ``train``.

Every subcommand accepts ``--json FILE`` (``-`` for stdout): then stdout holds only JSON,
and tables and progress go to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from space_capture.errors import SpaceCaptureError


def _emit_json(payload, dest: str | None) -> None:
    if dest is None:
        return
    text = json.dumps(payload, indent=2)
    if dest == "-":
        sys.stdout.write(text + "\n")
    else:
        Path(dest).parent.mkdir(parents=True, exist_ok=True)
        Path(dest).write_text(text + "\n")


def _log(args) -> "callable":
    stream = sys.stderr if getattr(args, "json", None) == "-" else sys.stdout
    return lambda *a: print(*a, file=stream)


def cmd_render(args) -> int:
    import gymnasium as gym

    from space_capture.controllers import make_controller
    from space_capture.rollout import rollout
    from space_capture.video import write_mp4

    env = gym.make("SpaceCapture-v0", scenario=args.scenario, render_mode="rgb_array",
                   width=args.width, height=args.height, camera_name=args.camera)
    ctrl = make_controller(args.controller, lambda_path=args.lambda_path)
    result = rollout(env, ctrl, render=True)
    path = write_mp4(result.frames, args.out, fps=env.unwrapped.metadata["render_fps"])
    env.close()
    log = _log(args)
    log(f"wrote {path} ({len(result.frames)} frames, {args.width}x{args.height}); "
        f"J = {result.J:.4f}, final error = {result.final_error_m:.4f} m")
    _emit_json(dict(result.summary(), video=str(path), frames=len(result.frames)), args.json)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from space_capture import __version__

    p = argparse.ArgumentParser(prog="space-capture", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"space-capture {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="write an MP4 of one episode")
    r.add_argument("--scenario", default="training", help="shipped name or TOML path")
    r.add_argument("--out", default="capture.mp4", help="output MP4 path")
    r.add_argument("--controller", default="zero", help="zero, clik or fis-clik")
    r.add_argument("--lambda", dest="lambda_path", default=None, help="Lambda JSON for fis-clik")
    r.add_argument("--width", type=int, default=640)
    r.add_argument("--height", type=int, default=480)
    r.add_argument("--camera", default="overview", help="MJCF camera name")
    r.add_argument("--json", default=None, help="write a JSON summary to FILE ('-' = stdout)")
    r.set_defaults(func=cmd_render)

    for extra in _EXTRA_COMMANDS:
        extra(sub)
    return p


_EXTRA_COMMANDS: list = []


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SpaceCaptureError as exc:
        print(f"space-capture {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"space-capture {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
