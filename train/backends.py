"""Where fitness evaluations run: in process, in a persistent local pool, or on Dask.

Every backend maps a list of gene vectors to a list of :class:`Evaluation` in order, so
the GA sees the same numbers whatever runs them. The pool's workers are started once and
keep their env and models for the whole run (:mod:`space_capture.train.fitness`); only
the gene vectors (30 floats) travel per evaluation.
"""

from __future__ import annotations

import abc
import contextlib
import logging
import multiprocessing as mp
from concurrent.futures import CancelledError, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from space_capture.checks import is_real
from space_capture.errors import SpaceCaptureError
from space_capture.train.fitness import Evaluation, evaluate_batch


class Backend(abc.ABC):
    name = "backend"
    #: what evaluates a chunk of gene vectors: ``(genes, *Backend.args)`` -> evaluations (a
    #: module-level function, so that it pickles to the pool's and Dask's workers)
    evaluator = staticmethod(evaluate_batch)

    def __init__(self, problem: str, scenario, penalty: float, trajectory: str = "direct", until_capture: bool = False):
        self.problem, self.scenario, self.penalty = problem, scenario, penalty
        self.trajectory, self.until_capture = trajectory, bool(until_capture)

    @property
    def args(self) -> tuple:
        """What follows the genes in each evaluator call: ``(problem, scenario, penalty,
        trajectory, until_capture)``."""
        return (self.problem, self.scenario, self.penalty, self.trajectory, self.until_capture)

    @abc.abstractmethod
    def map(self, genes: list[np.ndarray]) -> list[Evaluation]:
        """Evaluate every gene vector, results in the same order."""

    def close(self) -> None:  # noqa: B027
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class SerialBackend(Backend):
    """In-process evaluation, for debugging (``--workers 1``)."""

    name = "serial"

    def map(self, genes):
        return self.evaluator(list(genes), *self.args)


def _chunks(items: list, n: int) -> list[list]:
    k, r = divmod(len(items), n)
    out, start = [], 0
    for i in range(n):
        stop = start + k + (1 if i < r else 0)
        if stop > start:
            out.append(items[start:stop])
        start = stop
    return out


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the main process, which checkpoints and shuts them down."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def die_with_parent() -> None:
    """Have the kernel kill this process when its parent dies, however it ends (Linux's
    parent-death signal); nothing elsewhere or with an exotic libc."""
    import sys

    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        with contextlib.suppress(OSError):  # an exotic libc: no parent-death signal
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _worker_init(parent: int) -> None:
    """Ignore Ctrl-C, and die with the trainer whatever signal ended it: the kernel's
    parent-death signal on Linux, and everywhere a watchdog that polls the parent."""
    import os
    import threading
    import time

    _ignore_sigint()
    import signal

    # a forked worker inherits the trainer's handlers: the pool's close() ends it by SIGTERM
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="parent-watchdog").start()


#: the environment variable that names the pool's start method, overriding :func:`start_method`'s choice
START_METHOD_ENV = "SPACE_CAPTURE_START_METHOD"
#: the start methods it may name: a forkserver's workers are its children, not the trainer's
#: (:func:`_worker_init` ties them to the trainer)
START_METHODS = ("fork", "spawn")


def start_method() -> str:
    """How the pool starts its workers: ``"fork"`` on Linux while this process runs no
    thread but its main one (and tqdm's monitor: :func:`_other_threads`), else ``"spawn"``;
    or what ``SPACE_CAPTURE_START_METHOD`` names (``fork`` or ``spawn``, one this platform
    has), for a process whose native threads should not be forked.

    Forked workers start with the trainer's modules already imported (a spawned worker
    imports numpy, MuJoCo, numba and the package again: ``benchmarks/pool_start.py``). Both
    are the trainer's own children, which die with it (:func:`_worker_init`); no
    forkserver is left to outlive it. Forking a process that runs other Python threads can
    deadlock the child (a lock held by a thread the fork did not copy), so such a process
    spawns; the native threads of numpy's BLAS and MuJoCo's rollout pools are fork-safe or
    unused by the workers."""
    import os
    import sys

    chosen = os.environ.get(START_METHOD_ENV)
    if chosen is not None:
        allowed = [m for m in START_METHODS if m in mp.get_all_start_methods()]
        if chosen not in allowed:
            raise SpaceCaptureError(
                f"{START_METHOD_ENV}={chosen!r}: not a start method the pool takes here ({', '.join(allowed)})"
            )
        return chosen
    if sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods() and not _other_threads():
        return "fork"
    return "spawn"


def _other_threads() -> list:
    """This process's Python threads but the main one and tqdm's monitor, which lives as
    long as the process once a bar has been made (even a disabled one) and only sleeps and
    reads the bars' clocks under tqdm's lock: a worker never touches tqdm."""
    import threading

    main = threading.main_thread()
    return [t for t in threading.enumerate() if t is not main and type(t).__module__ != "tqdm._monitor"]


class PoolBackend(Backend):
    """A persistent local process pool (``--workers N``), started once per run."""

    name = "pool"

    def __init__(
        self, problem, scenario, penalty, workers: int, trajectory: str = "direct", until_capture: bool = False
    ):
        super().__init__(problem, scenario, penalty, trajectory, until_capture)
        if workers < 2:
            raise SpaceCaptureError(f"workers={workers!r}: a pool needs at least 2 workers")
        self.workers = workers
        import os

        self.start_method = start_method()
        self._pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=mp.get_context(self.start_method),
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )
        # start every worker now: forked, they are all made within the first submit, before
        # the trainer starts any thread of its own (the checkpoint writer, the progress
        # bar's monitor), so each fork copies one thread; spawned, they boot together
        # while the trainer sets up, instead of one at construction and the rest at the first map
        for _ in range(workers):
            self._pool.submit(os.getpid)

    def map(self, genes):
        # one contiguous chunk per worker: few messages, deterministic order
        chunks = _chunks([np.asarray(g, float) for g in genes], self.workers)
        try:
            futures = [self._pool.submit(self.evaluator, c, *self.args) for c in chunks]
            return [e for f in futures for e in f.result()]
        except BrokenProcessPool:
            raise SpaceCaptureError(self._broken()) from None

    def _broken(self) -> str:
        """Why the pool broke, as far as the trainer can tell: a worker died (killed, out of
        memory, a crash in native code), or, spawned, could not start."""
        hint = (
            "; spawned workers re-import the script that started the trainer, so a script "
            'calling Trainer.run needs it under `if __name__ == "__main__":`'
            if self.start_method == "spawn"
            else ""
        )
        return f"a pool worker ({self.start_method}ed) died or could not start: the run stops{hint}"

    def close(self):
        # the workers' half-done evaluations are worthless once the run stops: end them now,
        # so that neither a second Ctrl-C nor interpreter exit waits on them
        for proc in list(getattr(self._pool, "_processes", {}).values()):
            proc.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)


#: How long a trainer waits for a Dask scheduler to answer (``--dask-timeout``) [s].
DASK_TIMEOUT_S = 10.0


class DaskBackend(Backend):
    """Fitness evaluations on a Dask cluster (``--dask ADDRESS`` or ``--dask local``).

    A scheduler that does not answer within ``timeout`` [s] is a :class:`SpaceCaptureError`
    naming the address, raised before any evaluation. During the run, a worker that dies
    (killed, out of memory, a crash in native code) is replaced and its chunk retried, as
    Dask does; a chunk that killed every worker it was given (Dask's ``KilledWorker``), a
    lost scheduler, or one without any worker for ``timeout`` stops the run with one
    :class:`SpaceCaptureError` (``space-capture train``: one line, exit 2, the last
    checkpoint kept for ``--resume``); an evaluation's own error passes as it is. With
    ``address="local"`` the ``distributed`` loggers are silenced while the backend lives
    (its scheduler and nannies run in this process)."""

    name = "dask"

    def __init__(
        self,
        problem,
        scenario,
        penalty,
        address: str,
        workers: int = 2,
        trajectory: str = "direct",
        timeout: float = DASK_TIMEOUT_S,
        until_capture: bool = False,
    ):
        super().__init__(problem, scenario, penalty, trajectory, until_capture)
        if not (is_real(timeout) and timeout > 0):
            raise SpaceCaptureError(f"--dask-timeout {timeout!r} must be a positive number of seconds")
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - depends on the extra
            raise SpaceCaptureError("--dask needs the [dask] extra: pip install 'space-capture[dask]'") from exc
        self._cluster, self.address, self.timeout = None, address, float(timeout)
        self._distributed_level: int | None = None
        if address == "local":
            # its scheduler and nannies live in this process: their logs (INFO and up) would
            # bury the run's output, and a failure is the run's one line (map); restored at close
            self._distributed_level = logging.getLogger("distributed").level
            logging.getLogger("distributed").setLevel(logging.CRITICAL)
            try:
                # no dashboard; the scheduler's HTTP server (health routes), which Dask
                # starts anyway, on a free loopback port: its default, 8787, would take the
                # port of a dashboard the user runs, or warn where one holds it
                self._cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                )
                self.client = Client(self._cluster)
            except BaseException:
                self._restore_logs()
                raise
        else:
            self.client = _connect(Client, address, timeout)
        # a lost scheduler is reported in one line (map), not also in the client's tracebacks
        self._quiet = _LostScheduler()
        logging.getLogger("distributed.client").addFilter(self._quiet)

    def map(self, genes):
        # one contiguous chunk per worker, each evaluated in lockstep, as the pool does
        from distributed import KilledWorker
        from distributed.client import ClosedClientError
        from distributed.comm import CommClosedError

        self._wait_connected()
        futures: list = []
        try:
            workers = self._wait_for_workers()
            chunks = _chunks([np.asarray(g, float) for g in genes], workers)
            futures = self.client.map(
                self.evaluator,
                chunks,
                problem_name=self.problem,
                scenario=self.scenario,
                penalty=self.penalty,
                trajectory=self.trajectory,
                until_capture=self.until_capture,
                pure=False,
            )
            self._wait_for(futures)
            parts = self.client.gather(futures)
        except KilledWorker:
            raise SpaceCaptureError(
                f"--dask {self.address!r}: a chunk of evaluations killed every Dask worker it was given "
                "(out of memory, a crash in native code): the run stops"
            ) from None
        except (CancelledError, ClosedClientError, OSError) as exc:
            # an OSError that a future raised is the evaluation's own: it passes as it is
            own = isinstance(exc, OSError) and not isinstance(exc, CommClosedError)
            if own and any(f.status == "error" for f in futures):
                raise
            raise self._lost(f"during a generation ({type(exc).__name__})") from None
        return [e for part in parts for e in part]

    def _wait_for_workers(self) -> int:
        """The number of workers the scheduler has, waiting up to the timeout for one (a
        scheduler restarted after a loss comes back without its workers, which leave it)."""
        workers = self._worker_count()
        if workers:
            return workers
        try:
            self.client.wait_for_workers(1, timeout=self.timeout)
        except TimeoutError:
            raise SpaceCaptureError(
                f"--dask {self.address!r}: no Dask worker joined the scheduler within {self.timeout:g} s: the run stops"
            ) from None
        return max(1, self._worker_count())

    def _worker_count(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    def _wait_for(self, futures: list) -> None:
        """Wait for ``futures``, checking at every timeout that the scheduler still has a
        worker (Dask would wait for one forever)."""
        from distributed import wait

        while True:
            try:
                wait(futures, timeout=self.timeout)
                return
            except TimeoutError:
                self._wait_for_workers()

    def _wait_connected(self) -> None:
        """Return once the client is connected to its scheduler, waiting up to the timeout
        while it reconnects; else the scheduler is lost (evaluations sent while the client
        reconnects would never come back)."""
        import time

        deadline = time.monotonic() + self.timeout
        while self.client.status != "running":
            if self.client.status in ("closing", "closed") or time.monotonic() > deadline:
                raise self._lost(f"between two generations (the client is {self.client.status})")
            time.sleep(0.05)

    def _lost(self, when: str) -> SpaceCaptureError:
        return SpaceCaptureError(f"--dask {self.address!r}: the Dask scheduler was lost {when}: the run stops")

    def close(self):
        try:
            self.client.close()
            if self._cluster is not None:
                # best effort: a nanny restarting a killed worker can make it fail (its
                # processes are this one's children, ended with it in any case)
                with contextlib.suppress(Exception):
                    self._cluster.close()
        finally:
            logging.getLogger("distributed.client").removeFilter(self._quiet)
            self._restore_logs()

    def _restore_logs(self) -> None:
        if self._distributed_level is not None:
            logging.getLogger("distributed").setLevel(self._distributed_level)
            self._distributed_level = None


class _LostScheduler(logging.Filter):
    """Drops the Dask client's records of a lost connection to its scheduler (the tracebacks
    of its tries to reconnect, and its giving up), which :meth:`DaskBackend.map` reports as
    one :class:`SpaceCaptureError`."""

    def filter(self, record: logging.LogRecord) -> bool:
        import asyncio

        from distributed.comm import CommClosedError

        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, (asyncio.CancelledError, CancelledError, CommClosedError)):
            return False
        return not str(record.msg).startswith("Failed to reconnect to scheduler")


def _connect(client_cls, address: str, timeout: float):
    """A Dask client on ``address``, or one line saying why not within ``timeout`` [s]."""
    try:
        return client_cls(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:  # refused, unreachable, no answer in time
        raise SpaceCaptureError(
            f"--dask {address!r}: no Dask scheduler answered within {timeout:g} s ({type(exc).__name__})"
        ) from None
    except (ValueError, TypeError) as exc:  # a malformed address
        raise SpaceCaptureError(f"--dask {address!r}: not a scheduler address ({exc})") from None
    # something else answered there (a web server): Dask's reader fails in any way (it tried
    # to allocate exabytes for a length read from an HTTP reply)
    except Exception as exc:  # noqa: BLE001
        raise SpaceCaptureError(
            f"--dask {address!r}: what answered is not a Dask scheduler ({type(exc).__name__})"
        ) from None


def make_backend(
    problem: str,
    scenario,
    penalty: float,
    workers: int = 1,
    dask: str | None = None,
    trajectory: str = "direct",
    dask_timeout: float = DASK_TIMEOUT_S,
    until_capture: bool = False,
) -> Backend:
    if dask:
        return DaskBackend(
            problem,
            scenario,
            penalty,
            dask,
            workers=max(workers, 1),
            trajectory=trajectory,
            timeout=dask_timeout,
            until_capture=until_capture,
        )
    if workers <= 1:
        return SerialBackend(problem, scenario, penalty, trajectory, until_capture)
    return PoolBackend(problem, scenario, penalty, workers, trajectory, until_capture)
