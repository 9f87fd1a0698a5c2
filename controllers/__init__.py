"""Torque policies: Zero, CLIK and FIS+CLIK."""

from __future__ import annotations

from space_capture.controllers.base import Controller, Zero
from space_capture.controllers.clik import CLIK, SingularJacobianError
from space_capture.controllers.fis import MamdaniFIS, MFSet, systems_from_lambda, to_skfuzzy
from space_capture.controllers.fis_clik import FISCLIK, default_lambda, hand_designed_lambda
from space_capture.controllers.genes import GENES, load_lambda, save_lambda, validate_lambda
from space_capture.errors import ControllerError

CONTROLLERS = ("zero", "clik", "fis-clik")


def make_controller(name: str, lambda_path=None, **kwargs) -> Controller:
    """Build a controller by its CLI name (``zero``, ``clik``, ``fis-clik``).

    ``lambda_path`` selects a Lambda file for ``fis-clik``; ``kwargs`` go to the constructor.
    """
    if name == "zero":
        return Zero()
    if name == "clik":
        return CLIK(**kwargs)
    if name == "fis-clik":
        return FISCLIK.from_lambda(lambda_path, **kwargs) if lambda_path else FISCLIK(**kwargs)
    raise ControllerError(f"controller={name!r}: unknown, choose one of {list(CONTROLLERS)}")


__all__ = [
    "CLIK", "CONTROLLERS", "Controller", "FISCLIK", "GENES", "MFSet", "MamdaniFIS",
    "SingularJacobianError", "Zero", "default_lambda", "hand_designed_lambda", "load_lambda",
    "make_controller", "save_lambda", "systems_from_lambda", "to_skfuzzy", "validate_lambda",
]
