"""The controller protocol: ``reset(scenario)`` and ``__call__(observation) -> torques``.

A controller sees only the observation (what the servicer knows) and returns the five
generalised torques ``tau_s`` [N m] in the paper's order (eq. 10). It never reads the
env's ``MjData``.
"""

from __future__ import annotations

import abc

import numpy as np

from space_capture.envs.scenario import Scenario


class Controller(abc.ABC):
    """Base class of torque policies."""

    #: Short name used by the CLI and in result tables.
    name: str = "controller"

    def reset(self, scenario: Scenario | None = None) -> None:  # noqa: B027 - optional hook
        """Prepare for a new episode of ``scenario``."""

    @abc.abstractmethod
    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Torques ``tau_s`` [N m], shape (5,), for an observation of ``SpaceCapture-v0``."""


class Zero(Controller):
    """Applies no torque: the servicer drifts and the target tumbles (baselines, videos)."""

    name = "zero"

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return np.zeros(5)
