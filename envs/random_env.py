"""``SpaceCaptureRandom-v0``: a randomised capture task for learning (beyond the paper)."""

from __future__ import annotations

from typing import Any

from gymnasium.utils import EzPickle, seeding

from space_capture.envs.capture_env import SpaceCaptureEnv, check_options, check_seed
from space_capture.errors import EnvError, ScenarioError

SUITES = ("envelope", "random")
#: How many tumbles a reset draws at most until one is a start that reset accepts.
DRAWS = 100


class SpaceCaptureRandomEnv(SpaceCaptureEnv):
    """:class:`SpaceCaptureEnv` whose every ``reset(seed=...)`` draws a new tumble from
    ``self.np_random``: one of the tumbling envelope
    (:func:`~space_capture.envs.envelope.envelope_scenario`, 30 s, unfiltered) by default, or
    of the feasible random suite (:func:`~space_capture.envs.generator.random_scenario`, 5 s)
    with ``suite="random"``. The same seed gives the same episode, different seeds different
    ones; ``reset(options={"scenario": ...})`` still runs a given scenario. Every other
    argument is :class:`SpaceCaptureEnv`'s.

    A drawn tumble that ``reset`` refuses (the start checks of :class:`SpaceCaptureEnv`:
    a base whose target lies near the servicer, turned into it by the drawn attitude) is
    drawn again, up to :data:`DRAWS` times.

    ## Version history
    * v0: initial release (0.2). Refused draws are drawn again (0.3).
    """

    def __init__(self, suite: str = "envelope", **kwargs):
        if suite not in SUITES:
            raise EnvError(f"suite={suite!r} must be one of {list(SUITES)}")
        super().__init__(**kwargs)
        EzPickle.__init__(self, suite=suite, **kwargs)
        self.suite = suite
        self._base = self.scenario  # every draw starts from the constructor's scenario
        self._reset_done = False

    @property
    def episode_steps(self) -> int:
        """The current scenario's steps once reset, before that those of the suite's draws
        (30 s for the envelope, the constructor scenario's duration for the random suite)."""
        if self._reset_done or self.suite == "random":
            return self.scenario.n_steps
        from space_capture.envs.envelope import DURATION

        return round(DURATION / self._base.control_dt)

    def _draw(self):
        if self.suite == "envelope":
            from space_capture.envs.envelope import envelope_scenario

            return envelope_scenario(self.np_random, name="random-task", base=self._base)
        from space_capture.envs.generator import random_scenario

        return random_scenario(self.np_random, name="random-task", base=self._base)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._check_open()
        check_options(options)
        seed = check_seed(seed)
        self._reset_done = True
        if options and "scenario" in options:
            return super().reset(seed=seed, options=options)
        if seed is not None:  # seed first, so that the draw itself follows the seed
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        # a drawn start that reset refuses (a target near the servicer that the drawn attitude
        # turns into it) is drawn again, deterministically, so that an autoreset never stops
        # a training run; a base scenario that no draw makes a start is refused as the last
        for _ in range(DRAWS - 1):
            try:
                return super().reset(options=dict(options or {}, scenario=self._draw()))
            except ScenarioError:
                pass
        return super().reset(options=dict(options or {}, scenario=self._draw()))
