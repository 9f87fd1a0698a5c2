"""GA training of FIS+CLIK's Lambda (and of CLIK's weights) by rollouts."""

from space_capture.train.backends import DaskBackend, PoolBackend, SerialBackend, make_backend
from space_capture.train.fitness import PENALTY, Evaluation, evaluate
from space_capture.train.ga import GASettings, Trainer, TrainResult
from space_capture.train.problems import PROBLEMS, Problem, get_problem

__all__ = [
    "PENALTY",
    "PROBLEMS",
    "DaskBackend",
    "Evaluation",
    "GASettings",
    "PoolBackend",
    "Problem",
    "SerialBackend",
    "TrainResult",
    "Trainer",
    "evaluate",
    "get_problem",
    "make_backend",
]
