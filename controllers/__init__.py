"""Torque policies: Zero, CLIK and FIS+CLIK."""

from __future__ import annotations

from space_capture.controllers.base import Controller, Zero
from space_capture.errors import ControllerError

CONTROLLERS = ("zero",)


def make_controller(name: str, lambda_path=None, **kwargs) -> Controller:
    """Build a controller by its CLI name (``zero``, ``clik``, ``fis-clik``)."""
    if name == "zero":
        return Zero()
    raise ControllerError(f"controller={name!r}: unknown, choose one of {list(CONTROLLERS)}")


__all__ = ["CONTROLLERS", "Controller", "Zero", "make_controller"]
