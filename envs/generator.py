"""Seeded generator of random tumbling scenarios (the held-out generalisation suite).

Every scenario starts the servicer as in Table 4 and draws, from one
``numpy.random.Generator``:

* the target's 3-2-1 Euler angles, each uniform in ``[-max_tilt, max_tilt]`` [rad] (the
  capture face stays roughly towards +z, so a capture in ``duration`` is possible);
* the target body rates: a uniform random direction with magnitude uniform in
  ``[0, max_rate]`` [rad/s];
* optionally an anisotropic principal inertia: each moment ``18 (1 + u)``,
  ``u ~ U(-inertia_spread, inertia_spread)``, redrawn until it is physical;
* optionally a disturbance on the servicer's three attitude coordinates with amplitude
  uniform in ``[0, max_disturbance]`` [N m], frequency in ``[0.01, 0.05]`` [rad/s] and a
  uniform phase.
"""

from __future__ import annotations

import numpy as np

from space_capture.envs.scenario import Disturbance, Scenario, load_scenario
from space_capture.errors import ScenarioError


def random_scenario(
    rng: np.random.Generator,
    *,
    name: str = "random",
    base: Scenario | str = "training",
    max_tilt: float = 0.3,
    max_rate: float = 0.35,
    anisotropic: bool = True,
    inertia_spread: float = 0.3,
    max_disturbance: float = 0.004,
) -> Scenario:
    """Draw one random tumbling scenario (see the module docstring)."""
    for key, v in (("max_tilt", max_tilt), ("max_rate", max_rate),
                   ("inertia_spread", inertia_spread), ("max_disturbance", max_disturbance)):
        if not np.isfinite(v) or v < 0:
            raise ScenarioError(f"random_scenario: {key}={v!r} must be finite and >= 0")
    if inertia_spread >= 1:
        raise ScenarioError(f"random_scenario: inertia_spread={inertia_spread!r} must be < 1")
    base = load_scenario(base)
    euler = rng.uniform(-max_tilt, max_tilt, size=3)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    omega = direction * rng.uniform(0.0, max_rate)
    inertia = base.target_inertia
    if anisotropic:
        nominal = 18.0 if inertia is None else float(np.mean(inertia))
        while True:
            moments = nominal * (1.0 + rng.uniform(-inertia_spread, inertia_spread, size=3))
            a, b, c = moments
            if a + b >= c and b + c >= a and a + c >= b:
                break
        inertia = tuple(float(x) for x in moments)
    amp = np.zeros(5)
    freq = np.zeros(5)
    phase = np.zeros(5)
    if max_disturbance > 0:
        amp[:3] = rng.uniform(0.0, max_disturbance, size=3)
        freq[:3] = rng.uniform(0.01, 0.05, size=3)
        phase[:3] = rng.uniform(0.0, 2 * np.pi, size=3)
    return base.with_(
        name=name,
        target_euler0=tuple(float(x) for x in euler),
        target_omega0=tuple(float(x) for x in omega),
        target_inertia=inertia,
        disturbance=Disturbance(tuple(amp), tuple(freq), tuple(phase)),
        source=f"random_scenario({name})",
    )


def random_suite(n: int, seed: int, **kwargs) -> list[Scenario]:
    """``n`` random scenarios from ``seed``, named ``random-<seed>-<i>``; deterministic."""
    if n < 1:
        raise ScenarioError(f"random_suite: n={n!r} must be >= 1")
    rng = np.random.default_rng(seed)
    return [random_scenario(rng, name=f"random-{seed}-{i:03d}", **kwargs) for i in range(n)]
