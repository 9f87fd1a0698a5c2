"""Torque policies: Zero, CLIK and FIS+CLIK."""

from __future__ import annotations

import os

from space_capture.checks import short_repr
from space_capture.controllers.base import Controller, Zero
from space_capture.controllers.clik import CLIK, SingularJacobianError
from space_capture.controllers.fis import MamdaniFIS, MFSet, systems_from_lambda, to_skfuzzy
from space_capture.controllers.fis_clik import FISCLIK, default_lambda, hand_designed_lambda
from space_capture.controllers.generalized import (
    JACOBIANS,
    DynamicSingularityError,
    FloatingOwnModel,
    check_model_choice,
    make_own_model,
)
from space_capture.controllers.genes import (
    GENES,
    SHIPPED_LAMBDAS,
    SHIPPED_WEIGHTS,
    load_lambda,
    resolve_lambda,
    save_lambda,
    validate_lambda,
)
from space_capture.errors import ControllerError

CONTROLLERS = ("zero", "clik", "clik-tuned", "fis-clik")


def make_controller(
    name: str,
    lambda_path=None,
    weights_path=None,
    trajectory="direct",
    base: str = "fixed",
    jacobian: str = "generalized",
    **kwargs,
) -> Controller:
    """Build a controller by its CLI name (``zero``, ``clik``, ``clik-tuned``, ``fis-clik``).

    ``lambda_path`` selects a Lambda file or shipped name for ``fis-clik`` (default: the
    shipped ``default``, :data:`~space_capture.controllers.genes.SHIPPED_LAMBDAS`);
    ``weights_path`` a weights file or shipped name for ``clik-tuned`` (default:
    ``clik_tuned``); each controller ignores the one that is not its own, so that one call
    site builds them all (as ``bench`` does);
    ``trajectory`` the primary task's reference of the CLIK family (``"direct"``, the paper,
    or ``"predictive"``; :mod:`~space_capture.controllers.trajectory`); ``kwargs`` go to the
    constructor. The zero controller has no reference and ignores ``trajectory``.
    ``base`` (``"fixed"`` or ``"free-floating"``) and ``jacobian`` (``"generalized"`` or the
    ``"fixed"`` ablation) select the CLIK family's model (:mod:`~space_capture.controllers.generalized`).
    """
    from space_capture.controllers.trajectory import make_trajectory

    make_trajectory(trajectory)  # reject an unknown name before anything is built
    for key, value in (("lambda_path", lambda_path), ("weights_path", weights_path)):
        if value is not None and not isinstance(value, (str, os.PathLike)):
            raise ControllerError(f"{key}={short_repr(value)} must be a file path or a shipped name")
    if name == "zero":
        check_model_choice(base, jacobian)  # the CLIK family's check, though Zero uses neither
        if kwargs:
            raise ControllerError(f"controller 'zero' takes no options, got {sorted(kwargs)}")
        return Zero()
    _check_options(name, kwargs)
    kwargs["trajectory"] = trajectory
    if base != "fixed" or jacobian != "generalized":  # the paper's calls stay as they were
        kwargs["base"], kwargs["jacobian"] = base, jacobian
    if name == "clik":
        return _ablation_name(CLIK(**kwargs), base, jacobian)
    if name == "clik-tuned":
        ctrl = CLIK.from_weights("clik_tuned" if weights_path is None else weights_path, **kwargs)
        return _ablation_name(ctrl, base, jacobian)
    if name == "fis-clik":
        if lambda_path is not None and "lam" in kwargs:
            raise ControllerError("fis-clik: give lambda_path or lam, not both")
        ctrl = FISCLIK.from_lambda(lambda_path, **kwargs) if lambda_path is not None else FISCLIK(**kwargs)
        return _ablation_name(ctrl, base, jacobian)
    raise ControllerError(f"controller={name!r}: unknown, choose one of {list(CONTROLLERS)}")


def _check_options(name: str, kwargs: dict) -> None:
    """``kwargs`` are options of the controller ``name``'s constructor (one line naming the
    unknown ones, instead of Python's ``TypeError``)."""
    import inspect

    classes = {"clik": (CLIK,), "clik-tuned": (CLIK,), "fis-clik": (FISCLIK, CLIK)}.get(name)
    if classes is None:
        return  # an unknown name: refused below, by name
    known = {p for c in classes for p in inspect.signature(c.__init__).parameters} - {"self", "kwargs"}
    unknown = sorted(set(kwargs) - known)
    if unknown:
        raise ControllerError(f"controller {name!r}: unknown option(s) {unknown}; its options: {sorted(known)}")


def _ablation_name(ctrl: Controller, base: str, jacobian: str) -> Controller:
    """The fixed-base Jacobian on the free-floating base is named apart in every table."""
    if base != "fixed" and jacobian == "fixed":
        ctrl.name = f"{ctrl.name}-fixed-jacobian"
    return ctrl


__all__ = [
    "CLIK",
    "CONTROLLERS",
    "FISCLIK",
    "GENES",
    "JACOBIANS",
    "SHIPPED_LAMBDAS",
    "SHIPPED_WEIGHTS",
    "Controller",
    "DynamicSingularityError",
    "FloatingOwnModel",
    "MFSet",
    "MamdaniFIS",
    "SingularJacobianError",
    "Zero",
    "default_lambda",
    "hand_designed_lambda",
    "load_lambda",
    "make_controller",
    "make_own_model",
    "resolve_lambda",
    "save_lambda",
    "systems_from_lambda",
    "to_skfuzzy",
    "validate_lambda",
]
