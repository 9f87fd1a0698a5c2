"""What the GA tunes: FIS+CLIK's Lambda (the paper) or CLIK's constant weights (a baseline).

A problem is a gene table plus a way to turn a gene vector into a controller. The
``fis-clik`` problem uses the 30-gene table of :mod:`space_capture.controllers.genes`. The
``clik-weights`` problem, beyond the paper, tunes conventional CLIK's constant weights
``p_i`` (5 genes) and ``w_jk`` (6 genes) with the same GA budget, so that the FIS's benefit
is measured against a tuned CLIK rather than an arbitrary one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from space_capture.checks import short_repr
from space_capture.controllers import CLIK, FISCLIK
from space_capture.controllers import genes as G
from space_capture.errors import LambdaError


@dataclass(frozen=True)
class Problem:
    name: str
    genes: tuple[G.Gene, ...]

    @property
    def lower(self) -> np.ndarray:
        return np.array([g.low for g in self.genes])

    @property
    def upper(self) -> np.ndarray:
        return np.array([g.high for g in self.genes])

    @property
    def integer(self) -> np.ndarray:
        return np.array([g.integer for g in self.genes])

    @property
    def gene_names(self) -> list[str]:
        return [g.name for g in self.genes]

    def gene_space(self) -> list:
        return G.gene_space(self.genes)

    def validate(self, values, source: str = "genes") -> np.ndarray:
        return G.validate_genes(values, self.genes, source)

    def _ndim(self, values) -> int:
        """The number of dimensions of ``values``; a ragged nesting (rows of different
        lengths) is a :class:`LambdaError`."""
        try:
            return np.ndim(values)
        except ValueError:  # numpy refuses an inhomogeneous nesting
            raise LambdaError(
                f"genes: must be one vector of {len(self.genes)} genes or one per row, got rows of different lengths "
                f"{short_repr(values)}"
            ) from None

    def make_controller(self, trajectory: str = "direct", base: str = "fixed"):
        """A controller whose genes :meth:`apply` can replace cheaply (``base``: its model's
        servicer base, :mod:`space_capture.controllers.generalized`)."""
        cls = FISCLIK if self.name == "fis-clik" else CLIK
        return cls(trajectory=trajectory) if base == "fixed" else cls(trajectory=trajectory, base=base)

    def apply(self, controller, values) -> None:
        """Give ``controller`` the genes ``values`` without rebuilding its MuJoCo model:
        one gene vector (k,) for every row, or one per row (n, k) for a batched controller
        (each row validated with the same messages)."""
        arr = np.asarray(values, dtype=float) if self._ndim(values) == 2 else None
        if arr is not None and len(arr):  # each row validated with the same messages, all rows at once
            x = G.validate_gene_rows(arr, self.genes, lambda i: "genes")
        else:
            x = self.validate(values)
        if self.name == "fis-clik":
            controller.set_lambda(x)
        else:
            controller.p = x[..., :5].copy()
            controller.w = x[..., 5:].reshape((*x.shape[:-1], 3, 2)).copy()


PROBLEMS = {"fis-clik": Problem("fis-clik", G.GENES), "clik-weights": Problem("clik-weights", G.CLIK_WEIGHT_GENES)}


def get_problem(name: str) -> Problem:
    """The problem named ``name`` (:data:`PROBLEMS`)."""
    if not isinstance(name, str) or name not in PROBLEMS:
        raise LambdaError(f"problem={short_repr(name)}: choose one of {sorted(PROBLEMS)}")
    return PROBLEMS[name]
