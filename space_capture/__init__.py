"""space-capture: fuzzy-aided CLIK capture of a tumbling satellite in MuJoCo.

Importing the package registers the Gymnasium environment ``SpaceCapture-v0``.
"""

from __future__ import annotations

import os
import sys

# Offscreen rendering on a machine without a display: MuJoCo's EGL backend renders on the
# CPU through Mesa. Set before any renderer is created; a user's own choice is kept.
if "MUJOCO_GL" not in os.environ and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"


def _route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to the ``space_capture.mujoco`` logger instead of stdout and a
    ``MUJOCO_LOG.TXT`` in the working directory; a handler the user set is kept."""
    import logging

    import mujoco

    if mujoco.get_mju_user_warning() is None:
        log = logging.getLogger("space_capture.mujoco")
        mujoco.set_mju_user_warning(lambda msg: log.warning("MuJoCo: %s", msg))


_route_mujoco_warnings()

from space_capture.envs import ENV_ID, register_envs  # noqa: E402

register_envs()

__all__ = ["ENV_ID", "__version__", "register_envs"]
