"""The genetic algorithm of the paper's Optimization section (eq. 34, Table 4), on pygad.

Table 4 (MATLAB ``ga``) -> pygad:

=====================  ==============================  ======================================
MATLAB / Table 4       pygad                           difference
=====================  ==============================  ======================================
PopulationSize 20      ``sol_per_pop=20``              none
MaxGenerations 100     ``num_generations=100``         none
EliteCount 10 % = 2    ``keep_elitism=2``              none
Tournament, size 4     ``parent_selection_type=        none
                       "tournament"``, ``K_tournament
                       =4``
Scattered crossover    ``crossover_type="scattered"``  none (a uniform random mask per child)
CrossoverFraction 0.8  ``crossover_probability=0.8``   MATLAB makes 80 % of the non-elite
                                                       children by crossover and 20 % by
                                                       mutation alone; pygad crosses each
                                                       parent pair with probability 0.8 (else
                                                       copies a parent) and then mutates
                                                       every child
Mutation rate 0.1      ``mutation_type="random"``,     per gene, uniform within the gene's
                       ``mutation_probability=0.1``,   bounds (MATLAB ``mutationuniform``);
                       ``gene_space`` from the table   pygad also mutates crossover children
=====================  ==============================  ======================================

The initial population is uniform within the gene bounds (integer genes uniform over
their values), drawn from ``seed``; with ``seed_default`` its first member is the
hand-designed Lambda (or CLIK's default weights), as MATLAB's ``InitialPopulationMatrix``
allows, so elitism guarantees the result is never worse than the hand design. pygad maximises, so its fitness is ``-J``.

Everything that decides the result -- the population, both of pygad's random generators
and the deterministic fitness -- is checkpointed after every generation, so a resumed run
reaches the same best genes bit for bit, whatever the backend and the number of workers.
"""

from __future__ import annotations

import contextlib
import csv
import io
import logging
import numbers
import os
import random
import signal
import threading
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from space_capture.checks import is_count, is_real, short_repr
from space_capture.controllers.trajectory import TRAJECTORIES
from space_capture.envs.floating import BASES
from space_capture.envs.scenario import Scenario, load_scenario
from space_capture.envs.vector_env import MAX_NUM_ENVS
from space_capture.errors import CheckpointError, LambdaError, ScenarioError, SpaceCaptureError
from space_capture.fileio import ensure_writable_dir, write_atomic
from space_capture.train.backends import DASK_TIMEOUT_S, make_backend
from space_capture.train.checkpoint import CheckpointWriter, EncodedMapping, json_digest, load_checkpoint
from space_capture.train.fitness import PENALTY
from space_capture.train.problems import get_problem

log = logging.getLogger("space_capture.train")
#: pygad logs every exception of a run with its traceback before re-raising it; the trainer
#: reports those itself (one line from the CLI), so pygad's own logger stays silent.
_pygad_log = logging.getLogger("space_capture.train.pygad")
_pygad_log.addHandler(logging.NullHandler())
_pygad_log.propagate = False
CHECKPOINT = "checkpoint.json"
#: pygad's crossover types that a run may use
CROSSOVERS = ("scattered", "single_point", "two_points", "uniform")
#: The largest population and generation count a run takes: a process evaluates its share
#: of a generation on one vector env (at most MAX_NUM_ENVS rows; pygad holds whole
#: populations in memory too: 10**8 was killed for memory), and a checkpoint and a history
#: row are written per generation. Table 4's run is 20 x 100.
MAX_POPULATION = MAX_NUM_ENVS
MAX_GENERATIONS = 1_000_000
#: The most pool workers, each a process of its own (one per chunk of a generation: a pool
#: never starts more than the population's size).
MAX_WORKERS = 512
#: the largest GA seed (``random_seed`` of pygad, a 32-bit numpy seed)
MAX_SEED = 2**32 - 1
#: the longest a trainer may wait for a Dask scheduler (``--dask-timeout``) [s]
MAX_DASK_TIMEOUT_S = 3600.0


@dataclass(frozen=True)
class GASettings:
    """The settings of one GA run (Table 4 by default)."""

    problem: str = "fis-clik"
    scenario: str = "training"
    population: int = 20
    generations: int = 100
    crossover_probability: float = 0.8
    mutation_probability: float = 0.1
    elitism: int = 2
    tournament_size: int = 4
    crossover: str = "scattered"
    seed: int = 0
    penalty: float = PENALTY
    seed_default: bool = True
    #: beyond the paper: more scenarios whose J is added to the fitness (names or TOML paths)
    extra_scenarios: tuple[str, ...] = ()
    #: beyond the paper: the controllers' reference (controllers.trajectory)
    trajectory: str = "direct"
    #: beyond the paper: the servicer's base (envs.floating); "fixed" is the paper's
    base: str = "fixed"
    #: beyond the paper: each episode ends at capture (the env's terminate_on_capture), so J
    #: is the effort up to the capture; the envelope's protocol (bench --until-capture)
    until_capture: bool = False

    def __post_init__(self):
        self._check_types()
        for f in fields(self):  # numpy numbers as Python's, so that the checkpoint can hold them
            value = getattr(self, f.name)
            if isinstance(value, np.generic):
                object.__setattr__(self, f.name, value.item())
        get_problem(self.problem)
        object.__setattr__(self, "extra_scenarios", tuple(str(x) for x in self.extra_scenarios))
        for key, (ok, rule) in self._rules().items():
            if not ok:
                raise SpaceCaptureError(f"GA setting {key}={short_repr(getattr(self, key))} is invalid: {rule}")

    def _rules(self) -> dict[str, tuple[bool, str]]:
        """``{setting: (whether it holds, the rule it must follow)}`` for the values (their
        kinds already checked), in the order they are reported."""
        n = self.population
        return {
            "population": (4 <= n <= MAX_POPULATION, f"must be an integer in [4, {MAX_POPULATION}]"),
            "generations": (1 <= self.generations <= MAX_GENERATIONS, f"must be an integer in [1, {MAX_GENERATIONS}]"),
            "crossover_probability": (0 <= self.crossover_probability <= 1, "must be a probability in [0, 1]"),
            "mutation_probability": (0 <= self.mutation_probability <= 1, "must be a probability in [0, 1]"),
            "elitism": (0 <= self.elitism < n, f"must be an integer >= 0 and less than population={n}"),
            "tournament_size": (1 <= self.tournament_size <= n, f"must be an integer in [1, population={n}]"),
            "crossover": (self.crossover in CROSSOVERS, f"must be one of {', '.join(CROSSOVERS)}"),
            "penalty": (bool(np.isfinite(self.penalty) and self.penalty > 0), "must be a finite number > 0"),
            "trajectory": (self.trajectory in TRAJECTORIES, f"must be one of {', '.join(TRAJECTORIES)}"),
            "base": (self.base in BASES, f"must be one of {', '.join(BASES)}"),
            "seed": (  # pygad's (numpy's) seeds are 32-bit
                isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed <= MAX_SEED,
                f"must be a Python int in [0, 2**32 - 1 = {MAX_SEED}]",
            ),
        }

    def _check_types(self) -> None:
        """Each field of its declared kind (a checkpoint is untrusted JSON): integers, real
        numbers, strings, a flag and a list of scenario names."""

        def integer(v):
            return isinstance(v, numbers.Integral) and not isinstance(v, bool)

        kinds = {
            "a string": (lambda v: isinstance(v, str), ("problem", "scenario", "crossover", "trajectory")),
            "an integer": (integer, ("population", "generations", "elitism", "tournament_size", "seed")),
            "a real number": (is_real, ("crossover_probability", "mutation_probability", "penalty")),
            "true or false": (lambda v: isinstance(v, bool), ("seed_default", "until_capture")),
        }
        for what, (ok, keys) in kinds.items():
            for key in keys:
                if not ok(getattr(self, key)):
                    raise SpaceCaptureError(
                        f"GA setting {key}={short_repr(getattr(self, key))} is invalid: must be {what}"
                    )
        if not (
            isinstance(self.extra_scenarios, (list, tuple))
            and all(isinstance(x, (str, Path)) for x in self.extra_scenarios)
        ):
            raise SpaceCaptureError(
                f"GA setting extra_scenarios={short_repr(self.extra_scenarios)} is invalid: "
                "must be a list of scenario names or paths"
            )

    @property
    def scenarios(self):
        """The fitness scenario(s): one name or path, or a tuple when several are summed;
        on the free-floating base, the loaded scenarios with that base."""
        names: tuple[str | Scenario, ...] = (self.scenario, *self.extra_scenarios)
        if self.base != "fixed":
            names = tuple(load_scenario(n).with_(base=self.base) for n in names)
        return names if self.extra_scenarios else names[0]

    @classmethod
    def from_dict(cls, d: dict) -> GASettings:
        """The settings a checkpoint holds: every key of :data:`CHECKPOINT_SETTINGS` (each
        checkpoint ever written has them; a later field may be absent: its default), and no
        key that is not a field."""
        names = [f.name for f in fields(cls)]
        missing = [k for k in CHECKPOINT_SETTINGS if k not in d]
        if missing:
            raise CheckpointError(f"checkpoint settings miss keys {missing}")
        unknown = sorted(str(k) for k in d if k not in names)
        if unknown:
            raise CheckpointError(f"checkpoint settings hold unknown keys {short_repr(unknown)}; allowed: {names}")
        return cls(**d)


#: The settings every checkpoint has held since the first (format version 1); the fields
#: added later (extra_scenarios, trajectory, base, until_capture) take their defaults.
CHECKPOINT_SETTINGS = (
    "problem",
    "scenario",
    "population",
    "generations",
    "crossover_probability",
    "mutation_probability",
    "elitism",
    "tournament_size",
    "crossover",
    "seed",
    "penalty",
    "seed_default",
)


def _key(genes) -> str:
    return np.asarray(genes, dtype=np.float64).tobytes().hex()


def _rng_to_json(ga) -> tuple[list, list]:
    name, keys, pos, has_gauss, cached = ga.numpy_random_generator.get_state()
    version, internal, gauss = ga.python_random_generator.getstate()
    return [name, keys.tolist(), int(pos), int(has_gauss), float(cached)], [version, list(internal), gauss]


def _rng_from_json(ga, numpy_state, python_state, where: str = "corrupt checkpoint") -> None:
    """Restore both generators' states (``where``: the message's prefix, the checkpoint)."""
    try:
        name, keys, pos, has_gauss, cached = numpy_state
        ga.numpy_random_generator.set_state((name, np.array(keys, dtype=np.uint32), pos, has_gauss, cached))
        version, internal, gauss = python_state
        ga.python_random_generator.setstate((version, tuple(internal), gauss))
    except (TypeError, ValueError, OverflowError, IndexError, KeyError) as exc:
        reason = " ".join(str(exc).split())
        raise CheckpointError(f"{where}: the random generators' state cannot be restored ({reason})") from None


HISTORY_FIELDS = ("generation", "best_J", "mean_J", "worst_J", "evaluations", "evals_per_s")


def _check_state(state: dict, settings: GASettings, problem, where: str) -> None:
    """Every field of a checkpoint of its kind and consistent with the settings, so that
    a resumed run never fails half-way on what it restored."""

    def bad(key, why):
        raise CheckpointError(f"{where}: {key} {why}")

    gen = state["generation"]
    if not (is_count(gen) and gen <= settings.generations):
        bad("generation", f"= {gen!r} must be a whole number in [0, {settings.generations}]")
    if not is_count(state.get("evaluations", 0)):
        bad("evaluations", f"= {state.get('evaluations')!r} must be a whole number")
    best = state["best"]
    if set(best) != {"J", "genes"} or not (is_real(best["J"]) or best["J"] == float("inf")):
        bad("best", f"= {str(best)[:80]} must hold a J and genes")
    # J (eq. 34) is an effort, >= 0; none yet (inf) exactly when no genes were scored
    if not (best["J"] >= 0 and (best["genes"] is None) == (best["J"] == float("inf"))):
        bad("best", f"= {str(best)[:80]} must hold a J >= 0 with its genes, or J inf and no genes")
    try:
        for i, row in enumerate(state["population"]):
            problem.validate(row, source=f"{where}: population[{i}]")
        if best["genes"] is not None:
            problem.validate(best["genes"], source=f"{where}: best genes")
    except LambdaError as exc:
        raise CheckpointError(str(exc)) from None
    if not all(is_real(f) and f <= 0 for f in state["fitness"]):
        bad("fitness", "must hold real numbers <= 0 (pygad's fitness is -J)")
    digests = state.get("scenario_digests", [])  # checkpoints before 0.3 do not keep them
    if not (isinstance(digests, list) and all(isinstance(d, str) for d in digests)):
        bad("scenario_digests", f"= {str(digests)[:80]} must be a list of the scenarios' SHA-256 digests")
    if not all(isinstance(k, str) and is_real(v) and v >= 0 for k, v in state["cache"].items()):
        bad("cache", "must map gene keys to real numbers >= 0 (J)")
    if not all(
        isinstance(h, dict) and tuple(h) == HISTORY_FIELDS and all(is_real(v) for v in h.values())
        for h in state["history"]
    ):
        bad("history", f"must be a list of {{{', '.join(HISTORY_FIELDS)}}} records")
    # restoring the generators' states onto fresh ones proves them whole
    probe = SimpleNamespace(numpy_random_generator=np.random.RandomState(), python_random_generator=random.Random())
    _rng_from_json(probe, state["numpy_rng"], state["python_rng"], where)


@contextlib.contextmanager
def _locked(out: Path):
    """Hold ``out/.lock`` for the run: a second trainer on the same folder is refused."""
    import fcntl

    with open(out / ".lock", "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SpaceCaptureError(
                f"{out}: another trainer is running in this folder "
                "(its .lock is held); wait for it or use another --out"
            ) from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _check_settings_arg(name: str, settings) -> None:
    """``settings`` (the argument ``name``) must be a :class:`GASettings`."""
    if not isinstance(settings, GASettings):
        raise SpaceCaptureError(f"Trainer {name}={short_repr(settings)} must be a GASettings")


def _check_out_dir(out_dir) -> None:
    """``out_dir`` must be a path (whether it can be written is probed by the run)."""
    if not isinstance(out_dir, (str, os.PathLike)):
        raise SpaceCaptureError(f"Trainer out_dir={short_repr(out_dir)} must be a folder path")


def _check_trainer_args(settings, out_dir, workers, dask, dask_timeout) -> None:
    """The trainer's own arguments, as ``train``'s flags: a :class:`GASettings`, a folder
    path, ``workers`` an integer >= 1 (1 = serial, not a bool), ``dask`` a scheduler
    address or None, ``dask_timeout`` a finite number of seconds > 0."""
    _check_settings_arg("settings", settings)
    _check_out_dir(out_dir)
    if not (is_count(workers) and 1 <= workers <= MAX_WORKERS):
        raise SpaceCaptureError(
            f"Trainer workers={short_repr(workers)} must be an integer in [1, {MAX_WORKERS}] (1 = serial)"
        )
    if not (dask is None or (isinstance(dask, str) and dask.strip())):
        raise SpaceCaptureError(f"Trainer dask={short_repr(dask)} must be a scheduler address, 'local' or None")
    if not (is_real(dask_timeout) and 0 < dask_timeout <= MAX_DASK_TIMEOUT_S):
        raise SpaceCaptureError(
            f"Trainer dask_timeout={short_repr(dask_timeout)} must be a number of seconds "
            f"in (0, {MAX_DASK_TIMEOUT_S:g}]"
        )


def _load_scenarios(settings: GASettings) -> list[Scenario]:
    """The fitness scenarios (``scenario``, then ``extra_scenarios``), each loaded before any
    work; one that does not load is a :class:`ScenarioError` naming its setting
    (``scenario``, ``extra_scenarios[i]``)."""
    named = [("scenario", settings.scenario)]
    named += [(f"extra_scenarios[{i}]", spec) for i, spec in enumerate(settings.extra_scenarios)]
    out = []
    for key, spec in named:
        try:
            out.append(load_scenario(spec))
        except ScenarioError as exc:  # load_scenario reports unusable paths this way too
            raise ScenarioError(f"GA setting {key}={short_repr(spec)} does not load: {exc}") from None
    return out


@dataclass
class TrainResult:
    best_genes: np.ndarray | None  # None: interrupted before the first generation
    best_J: float
    generations: int
    evaluations: int
    wall_time_s: float
    interrupted: bool = False


class _CtrlC:
    """Ctrl-C (SIGINT) while a trainer runs, installed over Python's own handler in the main
    thread (else nothing changes). While the GA runs, the first press raises
    ``KeyboardInterrupt`` and sets :attr:`latched`, which the trainer also checks at each
    evaluation and generation (a ``KeyboardInterrupt`` that a finaliser swallows is only
    printed; under load one of the tests' was lost and the run went on). Once the GA has
    stopped, the run saves itself (its checkpoint, the workers stopped, best.json,
    history.csv, the fitness plot) and no press raises any more: the next one only says
    so, the one after quits at once with status 130 (the checkpoint is written atomically,
    the workers end with their parent). A ``KeyboardInterrupt`` there hung the pool's
    shutdown on a lock it held, or left the outputs half done, or turned into an
    ``ImportError`` inside matplotlib's import."""

    NOTICE = b"space-capture train: saving the run; Ctrl-C again to quit without it\n"

    def __init__(self):
        self.latched = False
        self._saving = False
        self._deferred = 0
        self._previous = None

    def __enter__(self) -> _CtrlC:
        if threading.current_thread() is threading.main_thread() and (
            signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)

    def saving(self) -> None:
        """The GA has stopped: from now on a press does not raise."""
        self._saving = True

    def _on_sigint(self, signum, frame) -> None:
        if not self._saving:
            self.latched = self._saving = True
            raise KeyboardInterrupt
        self._deferred += 1
        if self._deferred > 1:
            os._exit(130)
        os.write(2, self.NOTICE)


class Trainer:
    """Runs (or resumes) a GA, writing checkpoints and outputs into ``out_dir``."""

    def __init__(
        self,
        settings: GASettings,
        out_dir: str | Path,
        workers: int = 2,
        dask: str | None = None,
        progress: bool = True,
        video: bool = True,
        stream=None,
        dask_timeout: float = DASK_TIMEOUT_S,
    ):
        _check_trainer_args(settings, out_dir, workers, dask, dask_timeout)
        # a SHA-256 of each fitness scenario's content, kept in the checkpoint, so that a
        # resumed run refuses a scenario file that changed since (its J would not compare)
        self._digests = [json_digest(s.to_dict(), sort_keys=True) for s in _load_scenarios(settings)]
        self.settings = settings
        self.problem = get_problem(settings.problem)
        self.out = Path(out_dir)
        self.workers, self.dask, self.dask_timeout = workers, dask, dask_timeout
        self.progress, self.video, self.stream = progress, video, stream
        self.cache: dict[str, float] = {}
        self._cache_json = EncodedMapping()  # the cache's JSON, entry by entry as it grows
        self.history: list[dict] = []
        self.best: dict = {"J": float("inf"), "genes": None}
        self.generation = 0
        self.evaluations = 0
        self._state: dict | None = None

    # -- resume -------------------------------------------------------------------------
    @classmethod
    def resume(cls, out_dir: str | Path, expect: GASettings | None = None, **kwargs) -> Trainer:
        """A trainer that continues the run checkpointed in ``out_dir``."""
        _check_out_dir(out_dir)
        if expect is not None:
            _check_settings_arg("expect", expect)
        state = load_checkpoint(Path(out_dir) / CHECKPOINT)
        try:
            settings = GASettings.from_dict(state["settings"])
        except (TypeError, SpaceCaptureError) as exc:
            raise CheckpointError(f"{out_dir}: checkpoint settings are invalid: {exc}") from None
        if expect is not None and expect != settings:
            diff = {k: (v, getattr(settings, k)) for k, v in asdict(expect).items() if getattr(settings, k) != v}
            raise CheckpointError(
                f"{out_dir}: checkpoint does not match the requested run: "
                + ", ".join(f"{k}={a!r} (checkpoint has {b!r})" for k, (a, b) in diff.items())
            )
        try:
            t = cls(settings, out_dir, **kwargs)
        except ScenarioError as exc:
            raise CheckpointError(f"{out_dir}: the checkpoint's scenario does not load: {exc}") from None
        _check_state(state, settings, t.problem, f"{Path(out_dir) / CHECKPOINT}: corrupt checkpoint")
        if "scenario_digests" in state:  # checkpoints before 0.3 do not keep them
            specs, kept = (settings.scenario, *settings.extra_scenarios), state["scenario_digests"]
            changed = [spec for spec, a, b in zip(specs, kept, t._digests, strict=False) if a != b]
            if changed or len(kept) != len(specs):
                raise CheckpointError(
                    f"{out_dir}: the run's scenario {short_repr(changed[0] if changed else specs)} changed "
                    "since the checkpoint (its content's digest differs): restore it, or start a new run"
                )
        t.cache = {k: float(v) for k, v in state["cache"].items()}
        t.history = [dict(h) for h in state["history"]]
        t.best = {"J": float(state["best"]["J"]), "genes": state["best"]["genes"]}
        t.generation = int(state["generation"])
        t.evaluations = int(state.get("evaluations", 0))
        t._state = state
        return t

    # -- the run ------------------------------------------------------------------------
    def initial_population(self) -> np.ndarray:
        s, p = self.settings, self.problem
        rng = np.random.default_rng(s.seed)
        pop = p.lower + rng.random((s.population, len(p.genes))) * (p.upper - p.lower)
        ints = p.integer
        pop[:, ints] = rng.integers(
            p.lower[ints].astype(int), p.upper[ints].astype(int) + 1, size=(s.population, int(ints.sum()))
        )
        if s.seed_default:
            pop[0] = self._default_genes()
        return pop

    def _default_genes(self) -> np.ndarray:
        if self.problem.name == "fis-clik":  # the hand design, fixed in code: the run stays
            from space_capture.controllers import hand_designed_lambda  # reproducible after

            return hand_designed_lambda()  # its result ships as paper_protocol.json
        from space_capture.controllers import CLIK

        c = CLIK()
        return np.concatenate([c.p, c.w.reshape(-1)])

    def run(self) -> TrainResult:
        import pygad
        from tqdm.auto import tqdm

        s, p = self.settings, self.problem
        ensure_writable_dir(self.out, "Trainer out_dir")  # made, or OutputError naming it (a file, read-only)
        with _locked(self.out):
            return self._run(s, p, pygad, tqdm)

    def _run(self, s, p, pygad, tqdm) -> TrainResult:
        remaining = s.generations - self.generation
        start = time.perf_counter()
        if remaining <= 0:
            log.info("run already complete (%d generations)", self.generation)
            return self._finish(start, interrupted=False)
        pop = np.array(self._state["population"]) if self._state else self.initial_population()
        ga = pygad.GA(
            num_generations=remaining,
            num_parents_mating=s.population - s.elitism,
            fitness_func=self._fitness,
            fitness_batch_size=s.population,
            initial_population=pop,
            gene_type=[int if g.integer else float for g in p.genes],
            gene_space=p.gene_space(),
            parent_selection_type="tournament",
            K_tournament=s.tournament_size,
            keep_elitism=s.elitism,
            crossover_type=s.crossover,
            crossover_probability=s.crossover_probability,
            mutation_type="random",
            mutation_probability=s.mutation_probability,
            mutation_by_replacement=True,
            random_seed=s.seed,
            on_generation=self._on_generation,
            suppress_warnings=True,
            logger=_pygad_log,
        )
        if self._state:
            _rng_from_json(
                ga, self._state["numpy_rng"], self._state["python_rng"], f"{self.out / CHECKPOINT}: corrupt checkpoint"
            )
            ga.generations_completed = self.generation
        self._last_ga_state: dict | None = None
        interrupted = False
        with _CtrlC() as self._ctrl_c:
            with (
                CheckpointWriter() as self._writer,
                make_backend(
                    p.name,
                    s.scenarios,
                    s.penalty,
                    self.workers,
                    self.dask,
                    s.trajectory,
                    self.dask_timeout,
                    until_capture=s.until_capture,
                ) as backend,
            ):
                self._backend = backend  # connected (or refused) before the progress bar appears
                self._bar = tqdm(
                    total=s.generations,
                    initial=self.generation,
                    desc="GA",
                    unit="gen",
                    disable=not self.progress,
                    file=self.stream,
                )
                self._gen_start = time.perf_counter()
                self._gen_evals = 0
                try:
                    ga.run()
                    self._writer.flush()  # the last checkpoint, within reach of Ctrl-C's handling
                    self._ctrl_c.saving()
                except KeyboardInterrupt:
                    interrupted = True
                    self._ctrl_c.saving()
                    self._checkpoint(self._last_ga_state)  # keep the evaluations already done
                    self._writer.flush()
                    if (self.out / CHECKPOINT).exists():
                        log.warning(
                            "interrupted after generation %d; resume with --resume %s", self.generation, self.out
                        )
                    else:
                        log.warning("interrupted before the first generation ended: nothing to resume")
            self._bar.close()
            return self._finish(start, interrupted)

    def _stop_if_interrupted(self) -> None:
        ctrl_c = getattr(self, "_ctrl_c", None)
        if ctrl_c is not None and ctrl_c.latched:
            raise KeyboardInterrupt

    def _fitness(self, ga, solutions, indices):
        self._stop_if_interrupted()
        sols = np.atleast_2d(np.asarray(solutions, dtype=float))
        todo = [i for i, g in enumerate(sols) if _key(g) not in self.cache]
        if todo:
            results = self._backend.map([sols[i] for i in todo])
            for i, r in zip(todo, results, strict=True):
                self.cache.setdefault(_key(sols[i]), float(r.J))  # a key written once: the cache only grows
                self.evaluations += 1
                self._gen_evals += 1
                if r.J < self.best["J"]:
                    self.best = {"J": float(r.J), "genes": sols[i].tolist()}
        return [-self.cache[_key(g)] for g in sols]

    def _on_generation(self, ga) -> None:
        self.generation = int(ga.generations_completed)
        J = -np.asarray(ga.last_generation_fitness, dtype=float)
        elapsed = time.perf_counter() - self._gen_start
        self.history.append(
            {
                "generation": self.generation,
                "best_J": float(J.min()),
                "mean_J": float(J.mean()),
                "worst_J": float(J.max()),
                "evaluations": self._gen_evals,
                "evals_per_s": self._gen_evals / elapsed if elapsed > 0 else 0.0,
            }
        )
        numpy_rng, python_rng = _rng_to_json(ga)
        self._last_ga_state = {
            "population": np.asarray(ga.population, float).tolist(),
            "fitness": [float(f) for f in ga.last_generation_fitness],
            "numpy_rng": numpy_rng,
            "python_rng": python_rng,
            "generation": self.generation,
        }
        self._checkpoint(self._last_ga_state)
        self._bar.set_postfix_str(f"best J={self.best['J']:.1f}")
        self._bar.update()
        self._gen_start, self._gen_evals = time.perf_counter(), 0
        self._stop_if_interrupted()  # after the checkpoint: the run resumes from this generation

    def _checkpoint(self, ga_state: dict | None) -> None:
        if ga_state is None:
            ga_state = self._state
        if ga_state is None:  # interrupted before the first generation: nothing to resume
            return
        # copies of what the GA goes on mutating: the writer encodes it while the next
        # generation runs (self.best is replaced, never changed in place)
        self._writer.submit(
            self.out / CHECKPOINT,
            {
                "settings": asdict(self.settings),
                "generation": ga_state["generation"],
                "population": ga_state["population"],
                "fitness": ga_state["fitness"],
                "numpy_rng": ga_state["numpy_rng"],
                "python_rng": ga_state["python_rng"],
                "best": self.best,
                "history": list(self.history),
                "cache": self._cache_json.snapshot(self.cache),  # only the new entries encoded
                "evaluations": self.evaluations,
                "scenario_digests": self._digests,
            },
        )

    # -- outputs ------------------------------------------------------------------------
    def _finish(self, start: float, interrupted: bool) -> TrainResult:
        wall = time.perf_counter() - start
        best = np.array(self.best["genes"], dtype=float) if self.best["genes"] is not None else None
        result = TrainResult(best, float(self.best["J"]), self.generation, self.evaluations, wall, interrupted)
        if best is not None:
            self._write_outputs(result)
        return result

    def _write_outputs(self, result: TrainResult) -> None:
        from space_capture.train.outputs import write_best, write_fitness_plot, write_video

        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=HISTORY_FIELDS)
        w.writeheader()
        w.writerows(self.history)
        write_best(self.out / "best.json", self.problem, result, self.settings)  # the result first
        write_atomic(self.out / "history.csv", buf.getvalue(), "history")
        if self.history:
            write_fitness_plot(self.out / "fitness.png", self.history, self.settings)
        if self.video and not result.interrupted and result.best_genes is not None:
            scenario = self.settings.scenarios
            scenario = scenario[0] if isinstance(scenario, tuple) else scenario
            write_video(
                self.out / "best.mp4",
                self.problem,
                result.best_genes,
                scenario,
                self.settings.trajectory,
                self.settings.until_capture,
            )
