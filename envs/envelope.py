"""The tumbling envelope (beyond the paper): unfiltered random tumbles and a capture-window
oracle that labels each one from the scenario data alone.

Each tumble starts the servicer as in Table 4 and draws, from one ``numpy.random.Generator``:

* a uniformly random initial attitude of the target (a normalised 4-D Gaussian quaternion);
* a spin axis uniform on the sphere with ``|omega| ~ U[min_rate, max_rate]``
  ([0.05, 0.4] rad/s by default);
* an anisotropic principal inertia and a small disturbance on the servicer, as the random
  suite draws them (:func:`~space_capture.envs.generator.random_inertia`,
  :func:`~space_capture.envs.generator.random_disturbance`);
* a ``duration`` of 30 s.

Nothing is filtered: many tumbles never turn the capture face towards the servicer. The
:func:`oracle` integrates eq. 20 independently of MuJoCo and of any controller (scipy) and
applies the window definition of :mod:`space_capture.envs.window`: a tumble has a *clear*
window when an approach fits under :data:`CLEAR_SPEC` (stricter facing and reach, and a
second more of tracking than the planner needs), a *marginal* one when it fits only under
the planner's nominal :class:`~space_capture.envs.window.WindowSpec`, else *none*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from space_capture.envs.generator import (
    _check_bounds,
    _check_rng,
    _check_spread,
    _params,
    capture_point_track,
    iter_suite,
    random_disturbance,
    random_inertia,
)
from space_capture.envs.scenario import RANGES, Scenario, _shown, load_scenario
from space_capture.envs.window import Window, WindowSpec, find_window, geometry
from space_capture.errors import ScenarioError
from space_capture.rotations import quat_to_euler321

LABELS = ("clear", "marginal", "none")

#: The length of an envelope tumble [s].
DURATION = 30.0

#: A window that leaves room: 10 degrees more facing and 2 % more reach in hand, one more
#: second of tracking than the planner's nominal schedule.
CLEAR_SPEC = WindowSpec(
    max_facing=math.radians(65.0),
    transfer_facing=math.radians(80.0),
    reach_fraction=0.9,
    track_time=WindowSpec().track_time + 1.0,
)


def _check_envelope_arguments(rng, min_rate, max_rate, duration, inertia_spread, max_disturbance) -> None:
    """The arguments of :func:`envelope_scenario`, each named in a one-line error."""
    where = "envelope_scenario"
    _check_rng(where, rng)
    _check_bounds(
        where,
        (
            ("min_rate", min_rate, RANGES["target.omega0"][1]),  # [rad/s]
            ("max_rate", max_rate, RANGES["target.omega0"][1]),  # [rad/s]
            ("duration", duration, RANGES["duration"][1]),  # [s]
            ("inertia_spread", inertia_spread, 1.0),
            ("max_disturbance", max_disturbance, RANGES["disturbance.amplitude"][1]),  # [N m]
        ),
    )
    if min_rate > max_rate:
        raise ScenarioError(f"{where}: min_rate={_shown(min_rate)} exceeds max_rate={_shown(max_rate)}")
    _check_spread(where, inertia_spread)


def envelope_scenario(
    rng: np.random.Generator,
    *,
    name: str = "envelope",
    base: Scenario | str = "training",
    min_rate: float = 0.05,
    max_rate: float = 0.4,
    duration: float = DURATION,
    inertia_spread: float = 0.3,
    max_disturbance: float = 0.004,
) -> Scenario:
    """Draw one tumble of the envelope (module docstring).

    ``min_rate <= max_rate`` [rad/s] in ``[0, 2]``, ``duration`` [s] in ``(0, 600]`` (a whole
    number of the base's ``control_dt``), ``inertia_spread`` in ``[0, 1)``,
    ``max_disturbance`` [N m] in ``[0, 100]`` (the scenario's :data:`RANGES`); anything else
    is a one-line ScenarioError.
    """
    _check_envelope_arguments(rng, min_rate, max_rate, duration, inertia_spread, max_disturbance)
    base = load_scenario(base)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    omega = axis * rng.uniform(min_rate, max_rate)
    inertia = random_inertia(rng, base.target_inertia, inertia_spread)
    disturbance = random_disturbance(rng, max_disturbance)
    return base.with_(
        name=name,
        duration=float(duration),
        target_euler0=tuple(float(x) for x in quat_to_euler321(quat)),
        target_omega0=tuple(float(x) for x in omega),
        target_inertia=inertia,
        disturbance=disturbance,
        source=f"envelope_scenario({name})",
    )


def envelope_suite(n: int, seed: int, **kwargs) -> list[Scenario]:
    """``n`` tumbles from ``seed``, named ``envelope-<seed>-<i>``; deterministic per seed.

    ``n`` an integer >= 1, ``seed`` an integer >= 0 (not bools), ``kwargs`` those of
    :func:`envelope_scenario` but ``name``.
    """
    return list(iter_suite("envelope_suite", envelope_scenario, "envelope", n, seed, kwargs))


@dataclass(frozen=True)
class OracleResult:
    """The oracle's verdict on one scenario."""

    label: str  # "clear", "marginal" or "none"
    window: Window | None  # the earliest window under the spec that gave the label


def window_track(scenario: Scenario, dt: float | None = None):
    """``(times, distance [m], facing [rad])`` of the capture point over the episode, from an
    independent integration of eq. 20 (scipy), sampled every ``dt`` (the control step)."""
    dt = scenario.control_dt if dt is None else dt
    times = np.arange(round(scenario.duration / dt) + 1) * dt
    r_c, normals = capture_point_track(scenario, times)
    dist, facing = geometry(r_c, normals)
    return times, dist, facing


def oracle(scenario: Scenario, nominal: WindowSpec | None = None, clear: WindowSpec = CLEAR_SPEC) -> OracleResult:
    """Label a tumble ``clear``, ``marginal`` or ``none`` (module docstring)."""
    times, dist, facing = window_track(scenario)
    reach = _params().reach
    w = find_window(times, dist, facing, reach, clear)
    if w is not None:
        return OracleResult("clear", w)
    w = find_window(times, dist, facing, reach, nominal or WindowSpec())
    return OracleResult("marginal", w) if w is not None else OracleResult("none", None)
