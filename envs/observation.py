"""The observation vector's layout: one table, from which slices and docs derive.

The observation holds what the servicer knows under the paper's assumptions (section
"Problem Considerations"): its own state, and the target's attitude, rates and position
(the target's inertial properties and the capture point's motion are known).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: (name, size, unit, description) -- the single source of the layout.
FIELDS: tuple[tuple[str, int, str, str], ...] = (
    ("q", 5, "rad", "servicer Euler angles and arm joints [phi, theta, psi, theta1, theta2] (eq. 9)"),
    ("qdot", 5, "rad/s", "their rates"),
    ("target_quat", 4, "-", "target attitude quaternion (w, x, y, z), C_NT"),
    ("target_omega", 3, "rad/s", "target body rates omega_T in the target frame (eq. 20)"),
    ("target_position", 3, "m", "target centre r_T in N"),
    ("capture_pos", 3, "m", "capture point r_C in N (eq. 21)"),
    ("capture_vel", 3, "m/s", "capture point velocity in N (eq. 22, sign-corrected)"),
    ("capture_acc", 3, "m/s^2", "capture point acceleration in N"),
    ("ee_pos", 3, "m", "end-effector position x_e in N"),
    ("ee_vel", 3, "m/s", "end-effector velocity in N (eq. 23)"),
)
#: Appended to :data:`FIELDS` with ``base="free-floating"`` (:mod:`space_capture.envs.floating`);
#: the fixed-base layout stays as it is.
FLOATING_FIELDS: tuple[tuple[str, int, str, str], ...] = (
    ("base_pos", 3, "m", "servicer centre r_S in N (free-floating base only)"),
    ("base_vel", 3, "m/s", "its velocity in N (free-floating base only)"),
)


def _slices() -> dict[str, slice]:
    out, start = {}, 0
    for name, size, _, _ in FIELDS + FLOATING_FIELDS:
        out[name] = slice(start, start + size)
        start += size
    return out


SLICES: dict[str, slice] = _slices()
OBS_DIM: int = sum(f[1] for f in FIELDS)
#: Observation size with the free-floating base.
OBS_DIM_FLOATING: int = OBS_DIM + sum(f[1] for f in FLOATING_FIELDS)


def obs_dim(base: str = "fixed") -> int:
    """The observation size for a base (``"fixed"`` or ``"free-floating"``)."""
    return OBS_DIM if base == "fixed" else OBS_DIM_FLOATING


#: Finite bound of the observation box. The env's divergence check keeps every entry within
#: it: rates are capped by ``divergence_speed`` and a coordinate beyond it counts as divergence.
OBS_BOUND: float = 1e6


@dataclass(frozen=True)
class Observation:
    """A parsed observation; each attribute is a read-only view of the vector."""

    q: np.ndarray
    qdot: np.ndarray
    target_quat: np.ndarray
    target_omega: np.ndarray
    target_position: np.ndarray
    capture_pos: np.ndarray
    capture_vel: np.ndarray
    capture_acc: np.ndarray
    ee_pos: np.ndarray
    ee_vel: np.ndarray
    base_pos: np.ndarray | None = None  # free-floating base only
    base_vel: np.ndarray | None = None

    def map(self, fn) -> Observation:
        """The observation with ``fn`` applied to each field present (rows of a batch, ...)."""
        fields = (getattr(self, f) for f in self.__dataclass_fields__)  # in their order
        return Observation(*[None if v is None else fn(v) for v in fields])  # type: ignore[arg-type]

    @classmethod
    def parse(cls, obs) -> Observation:
        from space_capture.errors import ControllerError

        arr = np.asarray(obs, dtype=np.float64)
        if arr.shape not in ((OBS_DIM,), (OBS_DIM_FLOATING,)):
            raise ControllerError(
                f"observation must have shape ({OBS_DIM},) or "
                f"({OBS_DIM_FLOATING},) (free-floating base), got {arr.shape}"
            )
        slices = {n: s for n, s in SLICES.items() if s.stop <= len(arr)}
        if not np.all(np.isfinite(arr)):
            bad = [n for n, s in slices.items() if not np.all(np.isfinite(arr[s]))]
            raise ControllerError(f"observation fields {bad} hold non-finite values")
        return cls(**{name: arr[s] for name, s in slices.items()})


def markdown_table(base: str = "fixed") -> str:
    """The observation table as Markdown rows (used by the env docstring test); with
    ``base="free-floating"`` the rows appended for that base alone."""
    rows = ["| Index | Name | Unit | Description |", "|---|---|---|---|"]
    for name, _size, unit, desc in FIELDS if base == "fixed" else FLOATING_FIELDS:
        s = SLICES[name]
        rows.append(f"| {s.start}-{s.stop - 1} | `{name}` | {unit} | {desc} |")
    return "\n".join(rows)
