"""Two-input, one-output Mamdani fuzzy inference, vectorised in numpy (Figs. 6-7).

Every variable lives on the normalised universe ``(-0.5, 1.5)`` and has three triangular
MFs S, M, L defined by two parameters, a centre ``c`` and a spread ``s``:

* ``S = tri(-0.5, -0.5, c)``: 1 at the left edge, falling to 0 at ``c``;
* ``M = tri(c - s, c, c + s)``: peak at ``c``;
* ``L = tri(c, 1.5, 1.5)``: rising from 0 at ``c`` to 1 at the right edge.

For any ``c`` in ``(-0.5, 1.5)`` and ``s > 0`` every input in the universe has a positive
membership in S or L (or M = 1 at ``c``), so at least one of the nine rules fires for
every input pair and the output is always defined: any gene vector within the bounds of
:mod:`~space_capture.controllers.genes` gives a valid system.

Inference is Mamdani: min for AND, min for implication, max for aggregation, and the
centroid of the aggregated output, computed exactly (see :meth:`MamdaniFIS.defuzzify`). Inputs outside the universe
are clipped to it; a NaN input raises :class:`~space_capture.errors.FISError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from space_capture.controllers import fis_jit
from space_capture.controllers import genes as G
from space_capture.errors import FISError

UNIVERSE = (-0.5, 1.5)
GRID_POINTS = 801


@dataclass(frozen=True)
class MFSet:
    """Three triangular MFs (S, M, L) from a centre and a spread (module docstring)."""

    centre: float
    spread: float

    def __post_init__(self):
        lo, hi = UNIVERSE
        if not (lo < self.centre < hi) or not (self.spread > 0) or not np.isfinite(self.spread):
            raise FISError(
                f"MF parameters centre={self.centre!r}, spread={self.spread!r} need centre in {UNIVERSE} and spread > 0"
            )

    def corners(self) -> np.ndarray:
        c, s = self.centre, self.spread
        return np.array([UNIVERSE[0], c - s, c, c + s, UNIVERSE[1]])

    def triangles(self) -> list[list[float]]:
        """``[a, b, c]`` vertices of S, M, L (as scikit-fuzzy's ``trimf`` takes them)."""
        lo, hi = UNIVERSE
        c, s = self.centre, self.spread
        return [[lo, lo, c], [c - s, c, c + s], [c, hi, hi]]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Memberships, shape ``x.shape + (3,)``."""
        return _memberships(np.asarray(x, dtype=float), self.centre, self.spread)


@dataclass(frozen=True)
class MamdaniFIS:
    """A 2-input, 1-output Mamdani system with a 3x3 rule table of output MF indices.

    ``rules[a, b]`` is the consequent (0=S, 1=M, 2=L) of "if input1 is a and input2 is b".
    Inference is the one-row case of :class:`FISBank`.
    """

    in1: MFSet
    in2: MFSet
    out: MFSet
    rules: np.ndarray
    name: str = "fis"
    _bank: FISBank = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        rules = np.asarray(self.rules)
        if rules.shape != (3, 3) or not np.isin(rules, (0, 1, 2)).all():
            raise FISError(f"{self.name}: rules must be a 3x3 table of 0, 1, 2, got {self.rules!r}")
        object.__setattr__(self, "rules", rules.astype(int))
        object.__setattr__(self, "_bank", FISBank.stack([self]))

    def __call__(self, x1, x2) -> np.ndarray:
        """Crisp outputs in the universe for inputs of any matching shape (clipped)."""
        x1, x2 = _checked_inputs(self.name, x1, x2)
        shape = x1.shape
        return self._bank(x1.reshape(1, -1), x2.reshape(1, -1)).reshape(shape)

    def defuzzify(self, strength: np.ndarray) -> np.ndarray:
        """Centroid of ``max_k min(strength_k, MF_k(y))`` for rows of strengths (n, 3)."""
        strength = np.asarray(strength, dtype=float)
        return _defuzzify(strength, np.array(self.out.centre), np.array(self.out.spread))


@dataclass(frozen=True)
class FISBank:
    """R Mamdani systems of the same structure evaluated together (a GA population, or one
    system): row r has the MF parameters ``params[r] = (c1, s1, c2, s2, c_out, s_out)`` and
    the rule table ``rules[r]`` (3, 3). Built from validated systems by :meth:`stack`.
    """

    params: np.ndarray  # (R, 6)
    rules: np.ndarray  # (R, 3, 3) consequent indices
    name: str = "fis"
    _consequent: np.ndarray = field(init=False, repr=False, compare=False)

    _output: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        # _consequent[r, 0, rule, k]: whether rule (a, b) of system r concludes k
        object.__setattr__(self, "_consequent", (self.rules.reshape(-1, 1, 9, 1) == np.arange(3)).astype(float))
        # the output MFs' kink constants (R, 1, ...), which depend on Lambda only
        object.__setattr__(self, "_output", _output_knots(self.params[:, None, 4], self.params[:, None, 5]))

    @cached_property
    def kernel_rules(self) -> np.ndarray:
        """The rule table as the compiled kernels take it, (R, 9) int64, made once."""
        return np.ascontiguousarray(self.rules.reshape(-1, 9), dtype=np.int64)

    @classmethod
    def stack(cls, systems) -> FISBank:
        systems = list(systems)
        params = np.array(
            [[f.in1.centre, f.in1.spread, f.in2.centre, f.in2.spread, f.out.centre, f.out.spread] for f in systems],
            dtype=float,
        )
        return cls(params, np.array([f.rules for f in systems], dtype=int), systems[0].name)

    def __len__(self) -> int:
        return len(self.params)

    def take(self, rows) -> FISBank:
        """The bank of systems ``rows`` (indices, in order)."""
        idx = np.asarray(rows, dtype=int).reshape(-1)
        return FISBank(self.params[idx], self.rules[idx], self.name)

    def __call__(self, x1, x2) -> np.ndarray:
        """Crisp outputs (n, k) for inputs (n, k) (clipped): row i by system i, or every row
        by the only system (R = 1)."""
        x1, x2 = _checked_inputs(self.name, x1, x2)
        if x1.ndim != 2 or len(self) not in (1, x1.shape[0]):
            raise FISError(f"{self.name}: inputs of shape {x1.shape} need (n, k) with n = {len(self)}")
        if fis_jit.ENABLED:
            return fis_jit.infer(x1, x2, self.params, self.kernel_rules)
        return self.infer_numpy(x1, x2)

    def infer_numpy(self, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
        """The numpy path of :meth:`__call__` (checked inputs (n, k)); without numba the only one."""
        # (R, 1, 6) and (R, 1, 9, 3): broadcast over the k inputs
        return _infer_numpy(x1, x2, self.params[:, None, :], self._consequent, self._output)


def infer_together(calls: list) -> list[np.ndarray]:
    """The outputs of several banks on their inputs, ``calls`` a list of ``(bank, x1, x2)``:
    :meth:`FISBank.__call__` of each; without numba, for banks of one size on inputs of
    one row count, a single numpy pass over all the inputs side by side (each output's
    arithmetic is the same, the fixed cost of a pass is paid once)."""
    checked = [(bank, *_checked_inputs(bank.name, x1, x2)) for bank, x1, x2 in calls]
    sizes = {(len(bank), x1.ndim, x1.shape[0]) for bank, x1, _ in checked}
    R, ndim, n = next(iter(sizes))
    if fis_jit.ENABLED or len(sizes) != 1 or ndim != 2 or R not in (1, n):
        return [bank(x1, x2) for bank, x1, x2 in checked]  # one at a time (and its errors)
    ks = [x1.shape[1] for _, x1, _ in checked]
    par, cons, output = _side_by_side([bank for bank, _, _ in checked], ks)
    x1 = np.concatenate([x for _, x, _ in checked], axis=1)
    x2 = np.concatenate([x for _, _, x in checked], axis=1)
    return np.split(_infer_numpy(x1, x2, par, cons, output), np.cumsum(ks)[:-1], axis=1)


#: :func:`_side_by_side`'s arrays per (banks, input counts); a controller asks for the same
#: ones every step until its Lambda changes
_SIDE_BY_SIDE: dict[tuple, tuple] = {}


def _side_by_side(banks: list, ks: list) -> tuple:
    """The banks' MF parameters (R, K, 6), rule consequents (R, K, 9, 3) and output kink
    constants repeated for their ``ks`` inputs each and put side by side (K = sum ks), as
    :func:`_infer_numpy` takes them; computed once per banks and counts."""
    key = (*map(id, banks), *ks)
    hit = _SIDE_BY_SIDE.get(key)
    if hit is not None and all(a is b for a, b in zip(hit[0], banks, strict=True)):
        return hit[1]
    R = len(banks[0])
    par = np.concatenate(
        [np.broadcast_to(b.params[:, None, :], (R, k, 6)) for b, k in zip(banks, ks, strict=True)], axis=1
    )
    cons = np.concatenate(
        [np.broadcast_to(b._consequent, (R, k, 9, 3)) for b, k in zip(banks, ks, strict=True)], axis=1
    )
    arrays = (par, cons, _output_knots(par[:, :, 4], par[:, :, 5]))
    if len(_SIDE_BY_SIDE) >= 64:  # a GA swaps its banks every generation: keep the recent ones
        _SIDE_BY_SIDE.clear()
    _SIDE_BY_SIDE[key] = (tuple(banks), arrays)  # the banks kept alive, so their ids stay theirs
    return arrays


def _infer_numpy(
    x1: np.ndarray, x2: np.ndarray, par: np.ndarray, consequent: np.ndarray, output: tuple | None = None
) -> np.ndarray:
    """Outputs (n, k) for inputs (n, k), MF parameters ``par`` (R, k or 1, 6), rule
    consequents (R, k or 1, 9, 3) (:attr:`FISBank._consequent`) and, if given, the output
    kink constants of ``par`` (:func:`_output_knots`)."""
    lo, hi = UNIVERSE
    u = np.minimum(np.maximum(x1, lo), hi)
    v = np.minimum(np.maximum(x2, lo), hi)
    fire = np.minimum(
        _memberships(u, par[:, :, 0], par[:, :, 1])[..., :, None],
        _memberships(v, par[:, :, 2], par[:, :, 3])[..., None, :],
    )
    # max over the rules of each consequent (0 where none concludes it; fire >= 0)
    strength = (fire.reshape((*fire.shape[:2], 9, 1)) * consequent).max(axis=2)
    return _defuzzify(strength, par[:, :, 4], par[:, :, 5], output)


def _checked_inputs(name, x1, x2) -> tuple[np.ndarray, np.ndarray]:
    x1 = np.asarray(x1, dtype=float)
    x2 = np.asarray(x2, dtype=float)
    if np.isnan(x1).any() or np.isnan(x2).any():
        raise FISError(f"{name}: NaN input (input1={x1!r}, input2={x2!r})")
    if x1.shape != x2.shape:
        shape = np.broadcast_shapes(x1.shape, x2.shape)
        x1, x2 = np.broadcast_to(x1, shape), np.broadcast_to(x2, shape)
    return x1, x2


def _memberships(x: np.ndarray, c: np.ndarray | float, s: np.ndarray | float) -> np.ndarray:
    """Memberships ``x.shape + (3,)`` in S, M, L; ``c``, ``s`` broadcast against ``x``."""
    lo, hi = UNIVERSE
    out = np.empty((*x.shape, 3))
    out[..., 0] = (c - x) / (c - lo)
    out[..., 1] = 1.0 - np.abs(x - c) / s
    out[..., 2] = (x - c) / (hi - c)
    np.maximum(out, 0.0, out=out)
    return np.minimum(out, 1.0, out=out)


def _output_knots(c: np.ndarray, sp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kink points of :func:`_defuzzify`'s aggregate that depend on the output MFs
    ``c``, ``sp`` (any shape S) only: ``(knots, offset, slope)``, (S, 2, 4), (S, 1, 4) and
    (S, 1, 4). ``knots`` are the MF corners and the crossings of two MFs; edge k of the 4
    (S falling, M rising, M falling, L rising) reaches the level s at ``offset_k + slope_k s``.
    """
    lo, hi = UNIVERSE
    shape = np.shape(c)
    c, sp = np.asarray(c)[..., None], np.asarray(sp)[..., None]
    knots = np.empty((*shape, 2, 4))
    # MF corners; S meets M's rising edge, L meets M's falling edge; S and L meet (at 0) in c
    knots[..., 0, 0:1], knots[..., 0, 1:2], knots[..., 0, 2:3], knots[..., 0, 3:4] = lo, c - sp, c, c + sp
    knots[..., 1, 0:1] = hi
    knots[..., 1, 1:2] = c - sp * (c - lo) / (c - lo + sp) * 1.0
    knots[..., 1, 2:3] = c + sp * (hi - c) / (hi - c + sp)
    knots[..., 1, 3:4] = c
    offset, slope = np.empty((*shape, 1, 4)), np.empty((*shape, 1, 4))
    offset[..., 0, 0:1], offset[..., 0, 1:2], offset[..., 0, 2:3], offset[..., 0, 3:4] = c, c - sp, c + sp, c
    slope[..., 0, 0:1], slope[..., 0, 1:2], slope[..., 0, 2:3], slope[..., 0, 3:4] = -(c - lo), sp, -sp, hi - c
    return knots, offset, slope


def _defuzzify(strength: np.ndarray, c: np.ndarray, sp: np.ndarray, output: tuple | None = None) -> np.ndarray:
    """Centroid of ``max_k min(strength_k, MF_k(y))`` for strengths (..., 3) and output MF
    parameters ``c``, ``sp`` that broadcast against ``strength[..., 0]``; ``output``, if
    given, is :func:`_output_knots` of them (computed once per Lambda).

    The aggregate is piecewise linear with kinks only at the MF corners, the crossings
    of two MFs (both input-independent) and the points where an MF edge crosses a cut
    level; sampled at exactly those points, the polyline centroid is the exact centroid
    (a point that occurs twice adds a segment of zero width, which adds nothing).
    """
    lo, hi = UNIVERSE
    shape = strength.shape[:-1]
    knots, offset, slope = _output_knots(c, sp) if output is None else output
    c, sp = np.asarray(c)[..., None], np.asarray(sp)[..., None]
    y = np.empty((*shape, 5, 4))
    y[..., :2, :] = knots
    # each of the 4 MF edges at each level s
    y[..., 2:, :] = offset + slope * strength[..., :, None]
    y = y.reshape((*shape, 20))
    np.maximum(y, lo, out=y)
    np.minimum(y, hi, out=y)
    y.sort(axis=-1)
    # max_k min(s_k, MF_k(y)); the cut s_k <= 1 already caps each MF at 1
    s0, s1, s2 = strength[..., 0:1], strength[..., 1:2], strength[..., 2:3]
    mu = np.maximum(np.minimum(s0, (c - y) * (1.0 / (c - lo))), np.minimum(s1, 1.0 - np.abs(y - c) * (1.0 / sp)))
    np.maximum(mu, np.minimum(s2, (y - c) * (1.0 / (hi - c))), out=mu)
    np.maximum(mu, 0.0, out=mu)
    return _centroid_rows(y, mu)


def _centroid_rows(x: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Exact centroid of piecewise-linear memberships ``mu`` sampled at rows of ``x``.

    Per segment: area ``dx (y1 + y2) / 2`` and first moment
    ``dx (y1 (2 x1 + x2) + y2 (x1 + 2 x2)) / 6``.
    """
    x1, x2 = x[..., :-1], x[..., 1:]
    y1, y2 = mu[..., :-1], mu[..., 1:]
    dx = x2 - x1
    ysum = y1 + y2
    area = np.einsum("...j,...j->...", dx, ysum)
    # y1 (2 x1 + x2) + y2 (x1 + 2 x2) = (x1 + x2)(y1 + y2) + x1 y1 + x2 y2
    moment = np.einsum("...j,...j->...", dx, (x1 + x2) * ysum + x1 * y1 + x2 * y2)
    return moment / (3.0 * area)


def _fis_from_genes(lam: np.ndarray, mf_idx: np.ndarray, rule_idx: np.ndarray, name: str) -> MamdaniFIS:
    p = lam[mf_idx]
    rules = lam[rule_idx].round().astype(int).reshape(3, 3)  # [input1 level, input2 level]
    return MamdaniFIS(MFSet(p[0], p[1]), MFSet(p[2], p[3]), MFSet(p[4], p[5]), rules, name)


def systems_from_lambda(lam) -> tuple[MamdaniFIS, MamdaniFIS]:
    """FIS1 (angle, rate -> p) and FIS2 (distance, velocity -> w) from a 30-gene Lambda."""
    lam = G.validate_lambda(lam)
    return (
        _fis_from_genes(lam, G.FIS1_MF, G.FIS1_RULES, "FIS1"),
        _fis_from_genes(lam, G.FIS2_MF, G.FIS2_RULES, "FIS2"),
    )


def banks_from_lambdas(lam: np.ndarray) -> tuple[FISBank, FISBank]:
    """FIS1's and FIS2's banks of n Lambdas (n, 30): the banks that stacking
    :func:`systems_from_lambda` of each row gives, built in one pass; a bad row raises as
    :func:`systems_from_lambda` does."""
    # systems_from_lambda's check and message; Lambdas within the gene bounds make valid
    # systems (module docstring), so MFSet's and MamdaniFIS's own checks cannot fail after it
    lam = G.validate_gene_rows(lam, G.GENES, lambda i: "Lambda")
    banks = []
    for mf_idx, rule_idx, name in ((G.FIS1_MF, G.FIS1_RULES, "FIS1"), (G.FIS2_MF, G.FIS2_RULES, "FIS2")):
        # (c1, s1, c2, s2, c_out, s_out), as _fis_from_genes' MFSets hold them
        params = np.ascontiguousarray(lam[:, mf_idx])
        rules = np.ascontiguousarray(lam[:, rule_idx].round().astype(int).reshape(-1, 3, 3))
        banks.append(FISBank(params, rules, name))
    return banks[0], banks[1]


_LABELS = {"FIS1": ("angle", "rate", "p"), "FIS2": ("distance", "velocity", "w")}


def to_skfuzzy(lam) -> tuple:
    """The same two systems as scikit-fuzzy ``ControlSystem`` objects, for inspection.

    Each universe contains the MF corner points, so scikit-fuzzy's sampled MFs are exact.
    Returns ``(fis1, fis2)``; antecedents are named ``angle``/``rate`` and
    ``distance``/``velocity``, consequents ``p`` and ``w``.
    """
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    out = []
    for fis in systems_from_lambda(lam):
        n1, n2, no = _LABELS[fis.name]
        variables = []
        for mfs, label, kind in (
            (fis.in1, n1, ctrl.Antecedent),
            (fis.in2, n2, ctrl.Antecedent),
            (fis.out, no, ctrl.Consequent),
        ):
            universe = np.union1d(np.linspace(*UNIVERSE, GRID_POINTS), mfs.corners())
            universe = universe[(universe >= UNIVERSE[0]) & (universe <= UNIVERSE[1])]
            var = (
                kind(universe, label, defuzzify_method="centroid") if kind is ctrl.Consequent else kind(universe, label)
            )
            for level, tri in zip(G.LEVELS, mfs.triangles(), strict=True):
                var[level] = fuzz.trimf(universe, tri)
            variables.append(var)
        a, b, c = variables
        rules = [
            ctrl.Rule(a[G.LEVELS[i]] & b[G.LEVELS[j]], c[G.LEVELS[fis.rules[i, j]]]) for i in range(3) for j in range(3)
        ]
        out.append(ctrl.ControlSystem(rules))
    return tuple(out)
