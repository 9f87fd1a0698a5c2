"""Fuzzy-aided CLIK (FIS+CLIK): CLIK whose weights p_i and w_jk come from FIS1 and FIS2.

Inputs, normalised to the FIS universe (values outside ``(-0.5, 1.5)`` are clipped):

* FIS1, per coordinate i (one shared system for all five):
  ``angle = 2 |q_i - qbar_i| / (max_i - min_i)`` (0 at the centre of the range, 1 at a
  limit) and ``rate = 0.5 + 0.5 qdot_i sign(q_i - qbar_i) / rate_scale`` (0.5 at rest,
  1 when moving towards the nearer limit at ``rate_scale`` [rad/s], 0 moving away).
* FIS2, per CP-OP pair: ``distance = d_jk / safe_distance`` (0 at contact, 1 at
  ``safe_distance`` [m]) and ``velocity = 0.5 - 0.5 d_dot_jk / velocity_scale`` (1 when
  closing at ``velocity_scale`` [m/s], 0.5 at constant distance).

Outputs ``y`` in ``(-0.5, 1.5)`` map to weights ``p_i = p (y + 0.5)`` and
``w_jk = w (y + 0.5)``: a mid output ``y = 0.5`` gives CLIK's constant weight, and the
FIS can scale it between 0 and twice that.
"""

from __future__ import annotations

import functools
import operator
from pathlib import Path
from typing import cast

import numpy as np

from space_capture.assets import LAMBDA_DIR
from space_capture.checks import is_real, short_repr
from space_capture.controllers import fis_jit
from space_capture.controllers import genes as G
from space_capture.controllers.clik import CLIK
from space_capture.controllers.fis import banks_from_lambdas, infer_together
from space_capture.controllers.objectives import Proximity
from space_capture.envs.observation import Observation
from space_capture.errors import ControllerError
from space_capture.jit import _c

#: FIS+CLIK's default Lambda: ``multi_scenario.json`` (:data:`~space_capture.controllers.genes.SHIPPED_LAMBDAS`)
DEFAULT_LAMBDA_FILE = LAMBDA_DIR / G.SHIPPED_LAMBDAS["default"]

S, M, L = 0, 1, 2


def hand_designed_lambda() -> np.ndarray:
    """A Lambda designed by hand (before any GA), following the paper's intent.

    * All variables: M centred in the middle of the normalised range (0.5) with half-width
      0.4, so that S, M and L split the nominal range [0, 1] evenly.
    * FIS1: a coordinate near the centre of its range needs little joint-limit weight,
      one near a limit a large one, and more so when it moves towards the limit:
      rows angle S, M, L; columns rate S (moving away), M (still), L (approaching).
    * FIS2: an OP far away (distance L) needs little collision weight, a close one a large
      one, and more so when the CP approaches it: rows distance S, M, L; columns as above.
    """
    mf = [0.5, 0.4, 0.5, 0.4, 0.5, 0.5]
    fis1_rules = [
        [S, S, S],  # angle S: far from any limit
        [S, S, M],  # angle M
        [M, L, L],
    ]  # angle L: near a limit
    fis2_rules = [
        [M, L, L],  # distance S: close to the OP
        [S, M, L],  # distance M
        [S, S, M],
    ]  # distance L: beyond the safe distance
    lam = np.array(
        mf + functools.reduce(operator.iadd, fis1_rules, []) + mf + functools.reduce(operator.iadd, fis2_rules, []),
        dtype=float,
    )
    return G.validate_lambda(lam, "hand_designed_lambda")


def default_lambda() -> np.ndarray:
    """The shipped default Lambda (``default``: ``assets/lambdas/multi_scenario.json``,
    trained on the training and 3 random scenarios, never on testing), else the hand design."""
    if DEFAULT_LAMBDA_FILE.exists():
        return G.load_lambda(DEFAULT_LAMBDA_FILE)[0]
    return hand_designed_lambda()


class FISCLIK(CLIK):
    """CLIK with fuzzy weights (see the module docstring).

    Args:
        lam: the 30-gene Lambda (array); ``None`` uses :func:`default_lambda`.
        rate_scale: FIS1 rate normalisation [rad/s].
        safe_distance: FIS2 distance normalisation [m].
        velocity_scale: FIS2 velocity normalisation [m/s].
        **kwargs: the gains and nominal weights ``p``, ``w`` of :class:`CLIK`.
    """

    name = "fis-clik"

    def __init__(
        self, lam=None, rate_scale: float = 0.5, safe_distance: float = 0.5, velocity_scale: float = 0.5, **kwargs
    ):
        super().__init__(**kwargs)
        for key, v in (
            ("rate_scale", rate_scale),
            ("safe_distance", safe_distance),
            ("velocity_scale", velocity_scale),
        ):
            if not (is_real(v) and v > 0):
                raise ControllerError(f"{key}={short_repr(v)} must be a finite number > 0")
        self.set_lambda(default_lambda() if lam is None else lam)
        self.rate_scale = float(rate_scale)
        self.safe_distance = float(safe_distance)
        self.velocity_scale = float(velocity_scale)
        self.meta: dict = {}

    def set_lambda(self, lam) -> None:
        """Replace the fuzzy systems (cheap: the MuJoCo model is kept).

        ``lam`` is one Lambda (30,) for every row, or one per row (n, 30) for observations
        (n, 35) (the GA's population); ``fis1`` and ``fis2`` are then banks of n systems.
        """
        try:
            ndim = np.ndim(lam)  # nothing converted yet: the gene checks name a bad value
        except ValueError:  # a ragged nesting: rows of other lengths named row by row
            ndim = -1
            if isinstance(lam, (list, tuple)) and all(isinstance(r, (list, tuple, np.ndarray)) for r in lam):
                for i, row in enumerate(lam):
                    G.validate_genes(row, G.GENES, f"lam[{i}]")
        if ndim == 2:
            if len(lam) == 0:
                raise ControllerError("set_lambda: lam of shape (0, 30) holds no Lambda")
            self.lam = G.validate_gene_rows(lam, G.GENES, lambda i: f"lam[{i}]")
            self.fis1, self.fis2 = banks_from_lambdas(self.lam)
        else:
            self.lam = G.validate_lambda(lam)
            self.fis1, self.fis2 = banks_from_lambdas(self.lam[None])

    def narrowed(self, rows) -> FISCLIK:
        """:meth:`CLIK.narrowed`, with the rows' Lambda where Lambda is per row."""
        new = cast("FISCLIK", super().narrowed(rows))
        if np.ndim(self.lam) == 2 and len(self.lam) > 1:  # (else one Lambda serves every row)
            idx = np.asarray(rows, dtype=int).reshape(-1)
            new.lam, new.fis1, new.fis2 = self.lam[idx], self.fis1.take(idx), self.fis2.take(idx)
        return new

    @classmethod
    def from_lambda(cls, path: str | Path, **kwargs) -> FISCLIK:
        """Load a Lambda JSON file (``lambda``, ``gene_names``, ``meta``) or a shipped Lambda
        by name (``"paper_protocol"``, ``"multi_scenario"``, ...)."""
        lam, meta = G.load_lambda(path)
        ctrl = cls(lam, **kwargs)
        ctrl.meta = meta
        return ctrl

    def _fused_weights(self, n: int) -> tuple | None:
        """:meth:`CLIK._fused_weights` of FIS+CLIK: the banks and the inputs' constants as
        :func:`~space_capture.controllers.fis_jit.weights` takes them, for shared base gains
        and one Lambda or n (else None: :meth:`weights` takes the case)."""
        if getattr(self.weights, "__func__", None) is not FISCLIK.weights:  # a subclass's or an instance's own
            return None
        if not self._kernel_weights(n):
            return None
        obj = self.objectives
        fis = (
            _c(obj.q_mid),
            _c(obj.q_span),
            self._scales(),
            _c(self.fis1.params),
            self.fis1.kernel_rules,
            _c(self.fis2.params),
            self.fis2.kernel_rules,
        )
        return True, fis, _c(np.reshape(self.p, (1, -1))), _c(np.reshape(self.w, (1, -1)))

    def _kernel_weights(self, n: int) -> bool:
        """Whether the compiled weights (:func:`~space_capture.controllers.fis_jit.weights`)
        take n rows: shared base gains (per-row ones take numpy), one Lambda or n."""
        shared_gains = np.ndim(self.p) == 1 and np.ndim(self.w) == 2
        return shared_gains and len(self.fis1) in (1, n) and len(self.fis2) in (1, n)

    def _scales(self) -> np.ndarray:
        """The FIS inputs' scales as the kernels take them: rate_scale, safe_distance, velocity_scale."""
        return np.array([self.rate_scale, self.safe_distance, self.velocity_scale])

    def weights(self, o: Observation, prox: Proximity) -> tuple[np.ndarray, np.ndarray]:
        """``(p, w)`` of eqs. 32-33 from FIS1 and FIS2: (5,), (3, 2) for one observation,
        (n, 5), (n, 3, 2) for n rows (row i by Lambda row i where Lambda is per row)."""
        single = np.ndim(o.q) == 1
        q, qdot = np.atleast_2d(o.q), np.atleast_2d(o.qdot)
        n = len(q)
        if len(self.fis1) not in (1, n):
            raise ControllerError(f"{self.name}: {len(self.fis1)} Lambda rows for {n} observation rows")
        obj = self.objectives
        # the compiled twin of what follows, for 2-D rows
        if fis_jit.ENABLED and not single and self._kernel_weights(n):
            dist, rate = np.reshape(prox.distance, (n, -1)), np.reshape(prox.rate, (n, -1))
            p, w = fis_jit.weights(q, qdot, obj.q_mid, obj.q_span, dist, rate, self._scales(), self.fis1, self.fis2,
                                   np.asarray(self.p, dtype=float), np.reshape(self.w, -1).astype(float))  # fmt: skip
            return p, w.reshape(n, 3, 2)
        offset = q - obj.q_mid
        angle = 2.0 * np.abs(offset) / obj.q_span
        rate = 0.5 + 0.5 * qdot * np.sign(offset) / self.rate_scale
        distance = np.asarray(prox.distance).reshape(n, -1) / self.safe_distance
        velocity = 0.5 - 0.5 * np.asarray(prox.rate).reshape(n, -1) / self.velocity_scale
        bad = None
        if not single:  # a row's NaN input (a CP on an OP) spoils that row only: NaN weights
            bad = ~np.all(np.isfinite(np.hstack([angle, rate, distance, velocity])), axis=1)
            if bad.any():
                angle, rate, distance, velocity = (
                    np.where(bad[:, None], 0.5, x) for x in (angle, rate, distance, velocity)
                )
        y1, y2 = infer_together([(self.fis1, angle, rate), (self.fis2, distance, velocity)])
        p = self.p * (y1 + 0.5)
        w = self.w * (y2.reshape(n, 3, 2) + 0.5)
        if bad is not None and bad.any():
            p, w = np.where(bad[:, None], np.nan, p), np.where(bad[:, None, None], np.nan, w)
        return (p[0], w[0]) if single else (p, w)
