"""The single exception hierarchy of space-capture.

Every error raised for bad input derives from :class:`SpaceCaptureError`, and each also
derives from the matching built-in (``ValueError`` and friends) so that generic handlers
keep working.
"""

from __future__ import annotations

from gymnasium.error import ResetNeeded


class SpaceCaptureError(Exception):
    """Base class of every error raised by space-capture."""


class ModelError(SpaceCaptureError, ValueError):
    """The MJCF model lacks a public name or holds an inconsistent constant."""


class ScenarioError(SpaceCaptureError, ValueError):
    """A scenario file or object is invalid; the message names the file, key and value."""


class EnvError(SpaceCaptureError, ValueError):
    """An environment was constructed with an invalid or contradictory argument."""


class ResetNeededError(EnvError, ResetNeeded):
    """``step()`` before the first ``reset()``: an :class:`EnvError` that is also Gymnasium's
    ``ResetNeeded``, which its order-enforcing wrapper raises first on a ``gym.make`` env, so
    that ``except gymnasium.error.ResetNeeded`` catches both."""


class ActionError(SpaceCaptureError, ValueError):
    """An action has the wrong shape or holds a non-finite value."""


class ControllerError(SpaceCaptureError, ValueError):
    """A controller was constructed or called with invalid arguments."""


class FISError(SpaceCaptureError, ValueError):
    """A fuzzy inference system received a bad input or a bad parameter vector."""


class LambdaError(SpaceCaptureError, ValueError):
    """A Lambda (gene) vector or file is invalid; the message names the gene."""


class CheckpointError(SpaceCaptureError, ValueError):
    """A training checkpoint is corrupt or does not match the requested run."""


class OutputError(SpaceCaptureError, OSError):
    """An output file or folder cannot be written (read-only, full disk, no such place);
    the message names the path and the system's reason."""
