"""Capture windows of a tumbling target (beyond the paper): one definition for the
predictive planner and the scenario oracle.

At time ``t`` the capture point ``r_C`` lies on the target's capture face, whose outward
normal is ``n`` (the target's body z axis, eq. 21). Two quantities decide whether the arm
can dock there:

* the *distance* ``|r_C - r_S|`` from the servicer's centre ``r_S`` [m], to be within the
  fraction ``reach_fraction`` of the arm's reach ``rho_0 + 2 rho_1 + 2 rho_2``;
* the *facing angle* between ``n`` and the direction from ``r_C`` to ``r_S`` [rad]: 0 when
  the face looks straight at the servicer, pi/2 when it is edge-on.

An approach scheduled to start at ``t_s`` is *feasible* when, on the sampled track,

* during the transfer ``[t_s, t_s + transfer_time]`` (hold pose to the standoff point
  above the face) the facing angle is at most ``transfer_facing`` (the face is not turned
  away; the standoff point, not the capture point, is the goal here), and
* during the docking and the tracking ``[t_s + transfer_time, t_s + transfer_time +
  dock_time + track_time]`` it is within reach and faces the servicer within
  ``max_facing``.

The *window* is the maximal interval around the docking on which the second condition
holds; :func:`find_window` returns the earliest feasible approach and its window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from space_capture.checks import is_real
from space_capture.errors import SpaceCaptureError


@dataclass(frozen=True)
class WindowSpec:
    """Thresholds and durations of a feasible approach (module docstring)."""

    max_facing: float = math.radians(75.0)  # [rad], docking and tracking
    transfer_facing: float = math.radians(90.0)  # [rad], during the transfer
    reach_fraction: float = 0.92  # of the arm's reach
    transfer_time: float = 1.0  # [s], hold pose to the standoff point (the shortest)
    dock_time: float = 1.0  # [s], standoff point to the capture point along the normal
    track_time: float = 1.2  # [s], tracking: the capture second and a settling margin

    def __post_init__(self):
        for key in ("max_facing", "transfer_facing"):
            v = getattr(self, key)
            if not (is_real(v) and 0 < v <= math.pi):
                raise SpaceCaptureError(f"WindowSpec: {key}={v!r} must be in (0, pi] rad")
        if not (is_real(self.reach_fraction) and 0 < self.reach_fraction <= 1):
            raise SpaceCaptureError(f"WindowSpec: reach_fraction={self.reach_fraction!r} must be in (0, 1]")
        for key in ("transfer_time", "dock_time", "track_time"):
            v = getattr(self, key)
            if not (is_real(v) and v > 0):
                raise SpaceCaptureError(f"WindowSpec: {key}={v!r} must be a finite number > 0 [s]")

    @property
    def approach_time(self) -> float:
        """Transfer plus docking [s]."""
        return self.transfer_time + self.dock_time


@dataclass(frozen=True)
class Window:
    """The earliest feasible approach on a track: times in [s]."""

    start: float  # the transfer begins
    open: float  # the window opens (may precede start, or follow it by the lead-in)
    close: float  # the window closes (the track's end if it is still open there)
    truncated: bool  # True when ``close`` is only the end of the track
    dock: float = math.nan  # the docking begins (the transfer ends)


def geometry(r_c: np.ndarray, normals: np.ndarray, servicer=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """``(distance [m], facing angle [rad])`` of capture points (n, 3) with face normals (n, 3)."""
    rel = np.asarray(servicer, dtype=float) - np.asarray(r_c, dtype=float)
    dist = np.linalg.norm(rel, axis=-1)
    cos = np.einsum("...i,...i->...", np.asarray(normals, dtype=float), rel) / np.maximum(dist, 1e-12)
    return dist, np.arccos(np.clip(cos, -1.0, 1.0))


def transfer_steps(times, transfer_time) -> np.ndarray:
    """The grid steps (ints) a transfer of ``transfer_time`` [s] (one per grid time) takes
    on the uniform grid ``times`` [s], rounded up: the transfer starting at sample i ends at
    sample ``i + steps[i]`` (:func:`find_window`)."""
    t = np.asarray(times, dtype=float)
    tt = np.asarray(transfer_time, dtype=float)
    if tt.shape != t.shape or not (np.isfinite(tt).all() and (tt >= 0).all()):
        raise SpaceCaptureError(
            f"find_window: transfer_time must be one finite duration >= 0 per grid time, got shape {tt.shape}"
        )
    dt = (t[-1] - t[0]) / (len(t) - 1)
    return np.ceil(tt / dt - 1e-9).astype(int)


def _mask(name: str, value, shape: tuple) -> np.ndarray:
    mask = np.asarray(value, dtype=bool)
    if mask.shape != shape:
        raise SpaceCaptureError(f"find_window: {name} must have the shape of times {shape}, got {mask.shape}")
    return mask


def _first_admitted(hits: np.ndarray, ends: np.ndarray, admits) -> np.ndarray:
    """The first of ``hits`` whose docking index ``ends[hit]`` ``admits`` (a function of a
    grid index), asked in order and once per index; empty if none."""
    refused: set[int] = set()
    for h in hits.tolist():
        k = int(ends[h])
        if k in refused:
            continue
        if admits(k):
            return np.array([h])
        refused.add(k)
    return hits[:0]


def find_window(
    times,
    distance,
    facing,
    reach: float,
    spec: WindowSpec,
    t_from: float | None = None,
    transfer_time=None,
    dock_mask=None,
    start_mask=None,
) -> Window | None:
    """The earliest feasible approach starting at or after ``t_from`` (module docstring).

    ``times`` is a uniform grid [s]; ``distance`` and ``facing`` are sampled on it.
    ``transfer_time`` [s], one value per grid time, replaces ``spec.transfer_time`` for an
    approach starting then (a planner that knows how far its arm must travel);
    ``dock_mask``, one bool per grid time, admits only those docking times (a planner that
    knows where its arm can dock; or a function of a grid index returning that bool, asked
    about the candidates' docking indices in their order, once each, until one is admitted:
    the window of the mask of its answers, for a mask costly to compute in full), and
    ``start_mask`` only approaches starting then (one
    that knows which of its transfers keep clear of an obstacle). Returns ``None`` when no
    approach fits on the track.
    """
    if not isinstance(spec, WindowSpec):
        raise SpaceCaptureError(f"find_window: spec={spec!r} must be a WindowSpec")
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise SpaceCaptureError(f"find_window: times must be a 1-D grid of >= 2 samples, got shape {t.shape}")
    dt = (t[-1] - t[0]) / (len(t) - 1)
    if not (np.isfinite(t).all() and dt > 0 and np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-9)):
        raise SpaceCaptureError("find_window: times must be a finite, increasing, uniform grid")
    distance, facing = np.asarray(distance, dtype=float), np.asarray(facing, dtype=float)
    if distance.shape != t.shape or facing.shape != t.shape:
        raise SpaceCaptureError(
            f"find_window: distance {distance.shape} and facing {facing.shape} must have the shape of times {t.shape}"
        )
    if not is_real(reach) or reach <= 0:
        raise SpaceCaptureError(f"find_window: reach={reach!r} must be a finite number > 0 [m]")
    within = np.asarray(distance) <= spec.reach_fraction * reach
    ok_dock = within & (np.asarray(facing) <= spec.max_facing)
    ok_transfer = np.asarray(facing) <= spec.transfer_facing
    n1 = transfer_steps(t, np.full(len(t), spec.transfer_time) if transfer_time is None else transfer_time)
    n2 = math.ceil((spec.dock_time + spec.track_time) / dt - 1e-9)
    first = 0 if t_from is None else int(np.searchsorted(t, t_from - 1e-9))
    starts = np.arange(first, len(t))
    starts = starts[starts + n1[starts] + n2 <= len(t) - 1]  # schedules that fit on the track
    if len(starts) == 0:
        return None
    bad_t = np.concatenate([[0], np.cumsum(~ok_transfer)])
    bad_d = np.concatenate([[0], np.cumsum(~ok_dock)])
    ends = starts + n1[starts]
    # samples [i, i + n1] for the transfer and [i + n1, i + n1 + n2] for docking + tracking
    fine = ((bad_t[ends + 1] - bad_t[starts]) == 0) & ((bad_d[ends + n2 + 1] - bad_d[ends]) == 0)
    if dock_mask is not None and not callable(dock_mask):
        fine &= _mask("dock_mask", dock_mask, t.shape)[ends]
    if start_mask is not None:
        fine &= _mask("start_mask", start_mask, t.shape)[starts]
    hits = np.flatnonzero(fine)
    if callable(dock_mask):
        hits = _first_admitted(hits, ends, dock_mask)
    if len(hits) == 0:
        return None
    i = int(starts[hits[0]])
    k = int(ends[hits[0]])
    lo = k
    while lo > 0 and ok_dock[lo - 1]:
        lo -= 1
    hi = k + n2
    while hi < len(t) - 1 and ok_dock[hi + 1]:
        hi += 1
    return Window(
        start=float(t[i]), open=float(t[lo]), close=float(t[hi]), truncated=hi == len(t) - 1, dock=float(t[k])
    )
