"""Capture, defined once (beyond the paper).

*Captured* means the end-effector has stayed within ``tolerance`` (2 cm) of the capture
point, with its velocity relative to the capture point at most ``max_speed``
(0.05 m/s), continuously for ``hold_time`` (1 s), with no collision, no joint-limit
violation and no divergence before the end of that second. ``capture_time_s`` is the end
of that second.

The test runs on the env's samples: the reset state and the state after each control
step (``dt`` apart). "Continuously for 1 s" means every sample from the first one inside
the tolerances up to one ``hold_time`` later. A failure flagged in a step (the env checks
collisions and joint limits at every physics state within it) spoils the episode: no
capture can follow it. :class:`CaptureMonitor` is the one implementation; the env feeds
it online, and :func:`capture_time` replays a recorded history through it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from space_capture.checks import is_real
from space_capture.errors import SpaceCaptureError


@dataclass(frozen=True)
class CaptureCriterion:
    """Thresholds of the capture definition (module docstring)."""

    tolerance: float = 0.02  # [m]
    max_speed: float = 0.05  # [m/s]
    hold_time: float = 1.0  # [s]

    def __post_init__(self):
        for key in ("tolerance", "max_speed", "hold_time"):
            v = getattr(self, key)
            if not (is_real(v) and v > 0):
                raise SpaceCaptureError(f"CaptureCriterion: {key}={v!r} must be a finite number > 0")


class CaptureMonitor:
    """Online capture test: feed one sample at a time with :meth:`update`."""

    def __init__(self, criterion: CaptureCriterion | None = None):
        self.criterion = criterion or CaptureCriterion()
        self.reset()

    def reset(self) -> None:
        self.capture_time: float | None = None
        self.spoiled = False
        self._since: float | None = None

    @property
    def captured(self) -> bool:
        return self.capture_time is not None

    def update(self, t: float, distance: float, speed: float, failed: bool = False) -> bool:
        """One sample at time ``t`` [s]: ``|x_C - x_e|`` [m], ``|v_C - v_e|`` [m/s] and whether
        the step that led to it failed. Returns whether the target is captured (latched)."""
        if self.capture_time is not None:
            return True
        if failed:
            self.spoiled = True
        if self.spoiled:
            return False
        c = self.criterion
        if distance <= c.tolerance and speed <= c.max_speed:
            if self._since is None:
                self._since = t
            if t - self._since >= c.hold_time - 1e-9:
                self.capture_time = round(float(t), 9)  # [s], free of the clock's float drift
        else:
            self._since = None
        return self.capture_time is not None


def capture_time(t, distance, speed, failed=None, criterion: CaptureCriterion | None = None) -> float | None:
    """``capture_time_s`` of a recorded history (``None`` if never captured).

    ``t``, ``distance`` [m], ``speed`` [m/s] and ``failed`` (bool) hold one entry per sample;
    ``failed[k]`` says whether the step ending at sample ``k`` failed.
    """
    if criterion is not None and not isinstance(criterion, CaptureCriterion):
        raise SpaceCaptureError(f"capture_time: criterion={criterion!r} must be a CaptureCriterion")
    try:
        t, distance, speed = (np.asarray(a, dtype=float) for a in (t, distance, speed))
    except (TypeError, ValueError):
        raise SpaceCaptureError("capture_time: t, distance and speed must hold numbers") from None
    failed = np.zeros(len(t), dtype=bool) if failed is None else np.asarray(failed)
    if failed.dtype != bool:
        raise SpaceCaptureError(f"capture_time: failed must hold booleans, got dtype {failed.dtype}")
    if not (t.shape == distance.shape == speed.shape == failed.shape) or t.ndim != 1:
        raise SpaceCaptureError(
            f"capture_time: t, distance, speed and failed need one shape, got "
            f"{t.shape}, {distance.shape}, {speed.shape}, {failed.shape}"
        )
    if not (np.isfinite(t).all() and (np.diff(t) > 0).all()):
        raise SpaceCaptureError("capture_time: t must be finite and increasing [s]")
    monitor = CaptureMonitor(criterion)
    for row in zip(t, distance, speed, failed, strict=True):
        if monitor.update(*row):
            break
    return monitor.capture_time
