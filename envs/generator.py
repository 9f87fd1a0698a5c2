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

With ``feasible=True`` (the default) a draw is kept only if a capture is geometrically
possible at the end of the episode: over the last ``settle`` seconds the capture point
(from an independent integration of eq. 20) stays within ``reach_margin`` of the arm's
reach ``rho_0 + 2 rho_1 + 2 rho_2`` and its face looks towards the servicer
(``n . (-r_C/|r_C|) >= min_facing``). Many random tumbles turn the docking face away,
where no controller can succeed; those are redrawn.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterator
from functools import lru_cache

import numpy as np

from space_capture.checks import is_count, is_real, require_non_negative
from space_capture.envs.scenario import RANGES, Disturbance, Scenario, _plain, _shown, load_scenario
from space_capture.errors import ScenarioError
from space_capture.rotations import euler321_to_quat, quat_to_matrix

MAX_ATTEMPTS = 10_000


@lru_cache(maxsize=1)
def _params():
    from space_capture.envs.model import PhysicalParameters, load_model

    return PhysicalParameters.from_model(load_model(scene=False))


def target_track(scenario: Scenario, times: np.ndarray, rtol: float = 1e-8, atol: float = 1e-10, method: str = "RK45"):
    """Body rates (n, 3) and attitude quaternions (n, 4) of the torque-free target.

    Euler's equations (eq. 20) with the quaternion kinematics, integrated by scipy's
    ``solve_ivp`` independently of MuJoCo; the inertia defaults to the MJCF's.
    """
    from scipy.integrate import solve_ivp

    inertia = np.array(scenario.target_inertia or _params().inertia[3])  # principal [kg m^2]

    def rhs(_, y):
        w, (qw, qx, qy, qz) = y[:3], y[3:]
        return np.concatenate(
            [
                -np.cross(w, inertia * w) / inertia,
                0.5
                * np.array(
                    [
                        -qx * w[0] - qy * w[1] - qz * w[2],
                        qw * w[0] + qy * w[2] - qz * w[1],
                        qw * w[1] + qz * w[0] - qx * w[2],
                        qw * w[2] + qx * w[1] - qy * w[0],
                    ]
                ),
            ]
        )

    y0 = np.concatenate([scenario.target_omega0, euler321_to_quat(scenario.target_euler0)])
    sol = solve_ivp(rhs, (0.0, float(times[-1])), y0, t_eval=times, rtol=rtol, atol=atol, method=method)
    return sol.y[:3].T, sol.y[3:].T


def capture_point_track(scenario: Scenario, times: np.ndarray):
    """Capture point ``r_C(t)`` and face normal ``n(t)`` in N (eqs. 20-21)."""
    _, quats = target_track(scenario, times)
    normals = np.array([quat_to_matrix(q)[:, 2] for q in quats])
    return np.asarray(scenario.target_position) + _params().rho[3] * normals, normals


def is_feasible(
    scenario: Scenario,
    reach: float | None = None,
    *,
    settle: float = 1.5,
    reach_margin: float = 0.97,
    min_facing: float = 0.1,
) -> bool:
    """Whether a capture is geometrically possible at the end of ``scenario`` (see module)."""
    reach = _reach() if reach is None else reach
    times = np.linspace(max(0.0, scenario.duration - settle), scenario.duration, 16)
    r_c, n = capture_point_track(scenario, times)
    dist = np.linalg.norm(r_c, axis=1)
    facing = -np.einsum("ij,ij->i", n, r_c) / dist
    return bool(np.all(dist <= reach_margin * reach) and np.all(facing >= min_facing))


def _reach() -> float:
    """The arm's reach from the servicer centre, ``rho_0 + 2 rho_1 + 2 rho_2`` [m]."""
    return _params().reach


def _check_rng(where: str, rng) -> None:
    """``rng`` must be a ``numpy.random.Generator`` (``np.random.default_rng(seed)``)."""
    if not isinstance(rng, np.random.Generator):
        raise ScenarioError(f"{where}: rng={_shown(rng)} must be a numpy.random.Generator (np.random.default_rng)")


def _check_flags(where: str, flags) -> None:
    """Each ``(name, value)`` of ``flags`` must be a bool."""
    for key, value in flags:
        if not isinstance(value, (bool, np.bool_)):
            raise ScenarioError(f"{where}: {key}={_shown(value)} must be True or False")


def _check_bounds(where: str, bounds) -> None:
    """Each ``(name, value, high)`` of ``bounds`` must be a finite number in ``[0, high]``."""
    require_non_negative(tuple((key, _plain(value)) for key, value, _ in bounds), ScenarioError, f"{where}: ")
    for key, value, high in bounds:
        if value > high:
            raise ScenarioError(f"{where}: {key}={_shown(value)} must be <= {high} (the scenario's admissible range)")


def _check_spread(where: str, inertia_spread) -> None:
    """The inertia spread (already within [0, 1]) must stay below 1: a moment of 0 is no body."""
    if inertia_spread >= 1:
        raise ScenarioError(f"{where}: inertia_spread={_shown(inertia_spread)} must be < 1")


#: the most scenarios a suite may draw (each is drawn, checked and kept in memory before the
#: first episode: about 17 ms each, so this many take half an hour)
MAX_SUITE = 100_000


def _check_suite(where: str, n, seed, draw, kwargs) -> None:
    """``n`` an integer in [1, :data:`MAX_SUITE`], ``seed`` an integer >= 0, ``kwargs`` keywords of ``draw`` (not
    ``rng`` nor ``name``, which the suite sets)."""
    if not is_count(n) or not 1 <= n <= MAX_SUITE:
        raise ScenarioError(f"{where}: n={_shown(n)} must be an integer in [1, {MAX_SUITE}]")
    if not is_count(seed):
        raise ScenarioError(f"{where}: seed={_shown(seed)} must be an integer >= 0")
    allowed = [key for key in inspect.signature(draw).parameters if key not in ("rng", "name")]
    for key in kwargs:
        if key not in allowed:
            raise ScenarioError(f"{where}: unknown keyword {_shown(key)} (allowed: {allowed})")


def _check_random_arguments(rng, max_tilt, max_rate, inertia_spread, max_disturbance, flags, reach) -> None:
    """The arguments of :func:`random_scenario`, each named in a one-line error."""
    where = "random_scenario"
    _check_rng(where, rng)
    _check_bounds(
        where,
        (
            ("max_tilt", max_tilt, RANGES["target.euler0"][1]),  # [rad]
            ("max_rate", max_rate, RANGES["target.omega0"][1]),  # [rad/s]
            ("inertia_spread", inertia_spread, 1.0),
            ("max_disturbance", max_disturbance, RANGES["disturbance.amplitude"][1]),  # [N m]
        ),
    )
    _check_spread(where, inertia_spread)
    _check_flags(where, flags)
    if reach is not None and not (is_real(reach) and reach > 0):
        raise ScenarioError(f"{where}: reach={_shown(reach)} must be a finite number > 0 [m] (or None)")


def random_scenario(
    rng: np.random.Generator,
    *,
    name: str = "random",
    base: Scenario | str = "training",
    max_tilt: float = 0.3,
    max_rate: float = 0.4,
    anisotropic: bool = True,
    inertia_spread: float = 0.3,
    max_disturbance: float = 0.004,
    feasible: bool = True,
    reach: float | None = None,
) -> Scenario:
    """Draw one random tumbling scenario (see the module docstring).

    ``max_tilt`` [rad] in ``[0, 4 pi]``, ``max_rate`` [rad/s] in ``[0, 2]``, ``inertia_spread``
    in ``[0, 1)``, ``max_disturbance`` [N m] in ``[0, 100]`` (the scenario's :data:`RANGES`),
    ``reach`` [m] > 0 or ``None`` (the arm's); anything else is a one-line ScenarioError.
    """
    flags = (("anisotropic", anisotropic), ("feasible", feasible))
    _check_random_arguments(rng, max_tilt, max_rate, inertia_spread, max_disturbance, flags, reach)
    if not feasible:
        return _draw(rng, name, base, max_tilt, max_rate, anisotropic, inertia_spread, max_disturbance)
    for _ in range(MAX_ATTEMPTS):
        s = _draw(rng, name, base, max_tilt, max_rate, anisotropic, inertia_spread, max_disturbance)
        if is_feasible(s, reach):
            return s
    relax = f"max_tilt={_shown(max_tilt)} or max_rate={_shown(max_rate)}"
    if reach is not None:
        relax += f" or raise reach={_shown(reach)}"
    raise ScenarioError(f"random_scenario: no feasible scenario in {MAX_ATTEMPTS} draws; relax {relax}")


def _draw(rng, name, base, max_tilt, max_rate, anisotropic, inertia_spread, max_disturbance):
    base = load_scenario(base)
    euler = rng.uniform(-max_tilt, max_tilt, size=3)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    omega = direction * rng.uniform(0.0, max_rate)
    inertia = random_inertia(rng, base.target_inertia, inertia_spread) if anisotropic else base.target_inertia
    disturbance = random_disturbance(rng, max_disturbance)
    return base.with_(
        name=name,
        target_euler0=tuple(float(x) for x in euler),
        target_omega0=tuple(float(x) for x in omega),
        target_inertia=inertia,
        disturbance=disturbance,
        source=f"random_scenario({name})",
    )


def random_inertia(rng: np.random.Generator, nominal, spread: float) -> tuple[float, ...]:
    """Principal moments ``m (1 + u_i)``, ``u_i ~ U(-spread, spread)``, with ``m`` the mean of
    ``nominal`` (18 kg m^2 if ``None``), redrawn until they satisfy the triangle inequality."""
    m = 18.0 if nominal is None else float(np.mean(nominal))
    while True:
        moments = m * (1.0 + rng.uniform(-spread, spread, size=3))
        a, b, c = moments
        if a + b >= c and b + c >= a and a + c >= b:
            return tuple(float(x) for x in moments)


def random_disturbance(rng: np.random.Generator, max_amplitude: float) -> Disturbance:
    """A sinusoidal disturbance on the servicer's attitude coordinates (module docstring)."""
    amp, freq, phase = np.zeros(5), np.zeros(5), np.zeros(5)
    if max_amplitude > 0:
        amp[:3] = rng.uniform(0.0, max_amplitude, size=3)
        freq[:3] = rng.uniform(0.01, 0.05, size=3)
        phase[:3] = rng.uniform(0.0, 2 * np.pi, size=3)
    return Disturbance(tuple(amp), tuple(freq), tuple(phase))


def random_suite(n: int, seed: int, **kwargs) -> list[Scenario]:
    """``n`` random scenarios from ``seed``, named ``random-<seed>-<i>``; deterministic.

    ``n`` an integer >= 1, ``seed`` an integer >= 0 (not bools), ``kwargs`` those of
    :func:`random_scenario` but ``name``.
    """
    return list(iter_suite("random_suite", random_scenario, "random", n, seed, kwargs))


def iter_suite(where: str, draw, prefix: str, n, seed, kwargs: dict) -> Iterator[Scenario]:
    """The scenarios of a suite one by one, as they are drawn (``n``, ``seed`` and ``kwargs``
    checked first, before any): ``draw(rng, name=<prefix>-<seed>-<i>, **kwargs)`` in turn on
    one generator seeded with ``seed``, so the first k of n are the suite of k. A suite is
    the list of them; ``space-capture scenarios`` writes each as it comes."""
    _check_suite(where, n, seed, draw, kwargs)
    return _draws(draw, prefix, n, seed, kwargs)


def _draws(draw, prefix: str, n: int, seed: int, kwargs: dict) -> Iterator[Scenario]:
    rng = np.random.default_rng(seed)
    for i in range(n):
        yield draw(rng, name=f"{prefix}-{seed}-{i:03d}", **kwargs)
