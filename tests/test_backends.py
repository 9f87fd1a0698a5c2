"""Pool workers: any Ctrl-C sequence ends the trainer quickly, and workers die with it; an
unreachable Dask scheduler is one clear error within its timeout, and so are a chunk that
kills its Dask workers and a scheduler lost during a run."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _trainer(out):
    cmd = [
        sys.executable,
        "-m",
        "space_capture.cli",
        "train",
        "--workers",
        "2",
        "--generations",
        "50",
        "--population",
        "10",
        "--out",
        str(out),
        "--no-video",
        "--no-progress",
    ]
    return subprocess.Popen(
        cmd,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _children(pid):
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    if int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                        kids.append(int(entry))
            except (OSError, IndexError, ValueError):
                pass
    return kids


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _wait_for_workers(p, out, n=2, timeout=60.0):
    """The trainer's children once a first generation is checkpointed (the pool is busy)."""
    end = time.time() + timeout
    while time.time() < end:
        kids = _children(p.pid)
        if len(kids) >= n and (out / "checkpoint.json").exists():
            return kids
        time.sleep(0.2)
    raise AssertionError("the trainer never started its workers")


@linux_only
def test_two_quick_ctrl_c_end_the_pool_trainer_within_seconds(tmp_path):
    """The second Ctrl-C lands while the run saves itself: it is deferred (a KeyboardInterrupt
    inside matplotlib's import exited 1, one after the outputs killed Python's shutdown)."""
    p = _trainer(tmp_path / "run")
    kids = _wait_for_workers(p, tmp_path / "run")
    os.killpg(p.pid, signal.SIGINT)
    time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    assert p.wait(timeout=15) == 130
    assert all((tmp_path / "run" / f).exists() for f in ("checkpoint.json", "best.json", "history.csv"))
    time.sleep(1.0)
    assert not any(_alive(k) for k in kids)


@linux_only
def test_a_third_quick_ctrl_c_quits_the_saving_trainer_at_once(tmp_path):
    p = _trainer(tmp_path / "run")
    kids = _wait_for_workers(p, tmp_path / "run")
    for _ in range(3):
        os.killpg(p.pid, signal.SIGINT)
        time.sleep(0.02)
    assert p.wait(timeout=15) == 130
    assert b"Ctrl-C again to quit without it" in p.stdout.read()
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.1)
    assert not any(_alive(k) for k in kids)


@linux_only
def test_workers_die_with_a_killed_trainer(tmp_path):
    p = _trainer(tmp_path / "run")
    kids = _wait_for_workers(p, tmp_path / "run")
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=5)
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.1)
    assert not any(_alive(k) for k in kids)


def _closed_port() -> int:
    """A localhost port with nothing listening on it."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_an_unreachable_dask_scheduler_is_a_project_error_naming_the_address():
    from space_capture.errors import SpaceCaptureError
    from space_capture.train.backends import DaskBackend

    address = f"tcp://127.0.0.1:{_closed_port()}"
    with pytest.raises(SpaceCaptureError, match=f"--dask '{address}': no Dask scheduler answered within 0.5 s"):
        DaskBackend("fis-clik", "training", 1e9, address, timeout=0.5)


@pytest.mark.parametrize("address, fragment", [("notanaddress", "not a scheduler address")])
def test_a_malformed_dask_address_is_a_project_error(address, fragment):
    from space_capture.errors import SpaceCaptureError
    from space_capture.train.backends import DaskBackend

    with pytest.raises(SpaceCaptureError, match=fragment):
        DaskBackend("fis-clik", "training", 1e9, address, timeout=0.5)


@pytest.mark.parametrize("timeout", [0.0, -1.0, float("nan")])
def test_a_non_positive_dask_timeout_is_refused(timeout):
    from space_capture.errors import SpaceCaptureError
    from space_capture.train.backends import DaskBackend

    with pytest.raises(SpaceCaptureError, match="--dask-timeout"):
        DaskBackend("fis-clik", "training", 1e9, "tcp://127.0.0.1:1", timeout=timeout)


def test_train_with_an_unreachable_dask_exits_2_with_one_line_and_no_result(tmp_path, capsys):
    from space_capture.cli import main

    out = tmp_path / "run"
    rc = main(
        [
            "train",
            "--out",
            str(out),
            "--generations",
            "1",
            "--population",
            "4",
            "--no-video",
            "--no-progress",
            "--dask",
            f"tcp://127.0.0.1:{_closed_port()}",
            "--dask-timeout",
            "0.5",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "no Dask scheduler answered" in err
    assert not (out / "best.json").exists() and not (out / "checkpoint.json").exists()


def test_a_server_that_is_not_dask_is_a_project_error_not_a_crash():
    """An HTTP server on the port: Dask's reader read a length from its reply and tried to
    allocate exabytes; the trainer says what answered is no scheduler."""
    import socket
    import threading

    from space_capture.errors import SpaceCaptureError
    from space_capture.train.backends import DaskBackend

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(10.0)

    def answer() -> None:
        try:
            while True:
                conn, _ = server.accept()
                with conn:
                    conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello" * 10)
        except OSError:  # closed, or no client within the timeout
            pass

    threading.Thread(target=answer, daemon=True).start()
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    try:
        with pytest.raises(SpaceCaptureError, match="what answered is not a Dask scheduler"):
            DaskBackend("fis-clik", "training", 1e9, address, timeout=5.0)
    finally:
        server.close()


def _genes(n=4):
    from space_capture.controllers import hand_designed_lambda
    from space_capture.train.problems import get_problem

    base = np.asarray(hand_designed_lambda(), dtype=float)
    real = np.array([not g.integer for g in get_problem("fis-clik").genes])
    return [np.where(real, base * (1.0 + 0.02 * k), base) for k in range(n)]


_FORKED = """
import os, signal, sys, time
sys.path.insert(0, sys.argv[1])
from test_backends import _alive, _children, _genes
from space_capture.train.backends import PoolBackend, SerialBackend

import threading
from tqdm.auto import tqdm

signal.signal(signal.SIGTERM, lambda *_: None)  # a handler of the trainer's that forked workers inherit
tqdm(total=1, disable=True).close()  # a bar, as a trainer run before leaves: tqdm's monitor thread lives on
monitor = any(t.name == "tqdm_monitor" for t in threading.enumerate())
genes = _genes()
with PoolBackend("fis-clik", "training", 1e9, workers=2) as pool:
    kids = _children(os.getpid())  # started at construction, before any map
    agree = pool.map(genes) == SerialBackend("fis-clik", "training", 1e9).map(genes)
    pool._pool.submit(time.sleep, 30)  # a worker busy when the pool closes
    time.sleep(0.5)
    closing = time.monotonic()
quick = time.monotonic() - closing < 10 and not any(_alive(k) for k in kids)
print(pool.start_method, len(kids), agree, quick, monitor)
"""


@linux_only
def test_a_pool_started_with_no_other_thread_but_tqdms_monitor_forks_workers_that_score_as_serial_and_end_at_close():
    # a fresh process: the test session's own threads (Dask's, earlier tests') would make it spawn
    out = subprocess.run(
        [sys.executable, "-c", _FORKED, os.path.dirname(__file__)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    method, started, agree, ended, monitor = out.stdout.split()
    assert (method, agree, ended, monitor) == ("fork", "True", "True", "True") and int(started) >= 2


def test_a_pool_started_while_another_thread_runs_spawns_workers_that_score_alike():
    import threading

    from space_capture.train.backends import PoolBackend, SerialBackend

    genes = _genes()
    release = threading.Event()
    other = threading.Thread(target=release.wait, daemon=True)
    other.start()
    try:
        with PoolBackend("fis-clik", "training", 1e9, workers=2) as pool:
            assert pool.start_method == "spawn"
            spawned = pool.map(genes)
    finally:
        release.set()
        other.join()
    assert spawned == SerialBackend("fis-clik", "training", 1e9).map(genes)


def test_the_start_method_variable_overrides_the_choice(monkeypatch):
    from space_capture.train.backends import START_METHOD_ENV, start_method

    monkeypatch.setenv(START_METHOD_ENV, "spawn")
    assert start_method() == "spawn"


@pytest.mark.parametrize("value", ["", "threads", "FORK", " spawn", "forkserver"])
def test_an_unknown_start_method_is_one_error_naming_the_variable(monkeypatch, value):
    from space_capture.errors import SpaceCaptureError
    from space_capture.train.backends import START_METHOD_ENV, PoolBackend

    monkeypatch.setenv(START_METHOD_ENV, value)
    with pytest.raises(SpaceCaptureError, match=f"{START_METHOD_ENV}={value!r}: not a start method the pool takes"):
        PoolBackend("fis-clik", "training", 1e9, workers=2)


def _dies(batch: list, problem_name: str, scenario, penalty: float = 0.0, trajectory: str = "", until_capture=False):
    os._exit(3)  # a worker killed (out of memory, a crash in native code)


@pytest.mark.parametrize("method", ["fork", "spawn"] if sys.platform.startswith("linux") else ["spawn"])
def test_a_worker_that_dies_stops_the_run_with_one_project_error(monkeypatch, method):
    from space_capture.errors import SpaceCaptureError
    from space_capture.train.backends import START_METHOD_ENV, PoolBackend

    class DyingPool(PoolBackend):
        evaluator = staticmethod(_dies)

    monkeypatch.setenv(START_METHOD_ENV, method)
    dead = f"a pool worker \\({method}ed\\) died or could not start"
    with DyingPool("fis-clik", "training", 1e9, workers=2) as pool, pytest.raises(SpaceCaptureError, match=dead) as err:
        pool.map(_genes(2))
    # spawned workers re-import the trainer's script: the usual cause, named
    assert ('if __name__ == "__main__":' in str(err.value)) == (method == "spawn")


def _dask_backend(evaluator, address="local", **kwargs):
    """A :class:`DaskBackend` whose workers run ``evaluator`` (pickled by value, as a
    local function, for Dask's spawned workers)."""
    from space_capture.train.backends import DaskBackend

    class Backend(DaskBackend):
        pass

    Backend.evaluator = staticmethod(evaluator)
    return Backend("fis-clik", "training", 1e9, address, **kwargs)


def test_a_dask_worker_that_dies_once_is_replaced_and_its_chunk_scores_as_serial(tmp_path):
    from space_capture.train.fitness import evaluate_batch

    flag = str(tmp_path / "died")

    def dies_once(batch, *args, **kwargs):
        import os

        if not os.path.exists(flag):
            open(flag, "w").close()
            os._exit(3)  # the first worker to run a chunk is killed
        from space_capture.train.fitness import evaluate_batch

        return evaluate_batch(batch, *args, **kwargs)

    genes = _genes(2)
    with _dask_backend(dies_once, workers=1) as backend:
        out = backend.map(genes)
    assert os.path.exists(flag)
    assert [e.J for e in out] == [e.J for e in evaluate_batch(genes, "fis-clik", "training", 1e9)]


def test_a_chunk_that_kills_every_dask_worker_stops_the_run_with_one_project_error():
    import dask
    import distributed  # noqa: F401 - before the config is set: set first, its exit would drop Dask's defaults

    from space_capture.errors import SpaceCaptureError

    def dies(batch, *args, **kwargs):
        import os

        os._exit(3)  # a crash in native code, out of memory

    # Dask retries a chunk whose worker died (3 times by default): not here, to be quick
    quick = dask.config.set({"distributed.scheduler.allowed-failures": 0})
    with quick, _dask_backend(dies, workers=1) as backend, pytest.raises(SpaceCaptureError) as err:
        backend.map(_genes(2))
    assert "--dask 'local': a chunk of evaluations killed every Dask worker it was given" in str(err.value)
    assert "\n" not in str(err.value)


def _lost_scheduler_case(caplog, between: bool, tmp_path) -> None:
    """A scheduler closed while a chunk runs (or, ``between``, after one generation and
    before the next) stops the next map with one line within the client's timeout."""
    import logging

    from dask.distributed import LocalCluster

    from space_capture.errors import SpaceCaptureError

    started = tmp_path / "started"

    def slow(batch, *args, **kwargs):
        import time

        open(started, "w").close()
        time.sleep(0 if between else 60)  # still running when the scheduler goes
        return [None] * len(batch)

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    address = cluster.scheduler_address
    backend = _dask_backend(slow, address=address, timeout=3.0)
    try:
        if between:
            assert backend.map(_genes(2)) == [None, None]
            cluster.close()
        else:  # the scheduler goes once the chunk runs
            import threading

            def close_once_started():
                while not started.exists():
                    time.sleep(0.05)
                cluster.close()

            threading.Thread(target=close_once_started, daemon=True).start()
        start = time.monotonic()
        with pytest.raises(SpaceCaptureError) as err:
            backend.map(_genes(2))
        assert time.monotonic() - start < 30  # the client's timeout (3 s) to reconnect, then the line
    finally:
        backend.close()
        cluster.close()
    when = "between two generations" if between else "during a generation"
    assert f"--dask {address!r}: the Dask scheduler was lost {when}" in str(err.value)
    assert "\n" not in str(err.value)
    # the loss is that one line, not also the client's traceback of its reconnection
    client_errors = [r for r in caplog.records if r.name == "distributed.client" and r.levelno >= logging.ERROR]
    assert not client_errors
    assert not logging.getLogger("distributed.client").filters  # the filter goes with the backend


def test_a_dask_scheduler_lost_during_a_generation_stops_the_run_with_one_project_error(caplog, tmp_path):
    _lost_scheduler_case(caplog, False, tmp_path)


def test_a_dask_scheduler_lost_between_generations_stops_the_next_with_one_project_error(caplog, tmp_path):
    _lost_scheduler_case(caplog, True, tmp_path)


def test_an_evaluation_error_on_dask_is_raised_as_it_is_not_as_a_lost_scheduler():
    def missing(batch, *args, **kwargs):
        raise FileNotFoundError(2, "No such file or directory", "/data/lambda.json")

    with _dask_backend(missing, workers=1) as backend, pytest.raises(FileNotFoundError, match=r"/data/lambda\.json"):
        backend.map(_genes(2))


def test_a_dask_scheduler_without_workers_stops_the_run_with_one_project_error_not_a_hang():
    """A scheduler restarted after a loss comes back without its workers (they leave it):
    Dask would wait for one forever."""
    from dask.distributed import LocalCluster

    from space_capture.errors import SpaceCaptureError

    cluster = LocalCluster(n_workers=0, processes=False, dashboard_address=None)
    try:
        with _dask_backend(_never_called, address=cluster.scheduler_address, timeout=1.0) as backend:
            start = time.monotonic()
            with pytest.raises(SpaceCaptureError, match="no Dask worker joined the scheduler within 1 s") as err:
                backend.map(_genes(2))
            assert time.monotonic() - start < 15
            assert "\n" not in str(err.value)
    finally:
        cluster.close()


def _never_called(batch, *args, **kwargs):
    raise AssertionError("no worker should have run this")


def test_a_local_dask_cluster_keeps_its_logs_quiet_while_it_lives_and_restores_them():
    import logging

    import distributed  # noqa: F401 - its import sets its loggers' levels: read them after it

    before = logging.getLogger("distributed").level
    with _dask_backend(_never_called, workers=1):
        assert logging.getLogger("distributed").level == logging.CRITICAL  # its failures are the run's one line
    assert logging.getLogger("distributed").level == before


def test_a_local_dask_cluster_binds_no_fixed_port_nor_any_but_loopback():
    import socket
    import warnings

    with socket.socket() as held:  # the default port, held as a user's own dashboard would hold it
        held.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            held.bind(("127.0.0.1", 8787))
        except OSError:
            pytest.skip("port 8787 is taken on this machine")
        held.listen()
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # Dask warns where its HTTP server finds its port taken
            with _dask_backend(_never_called, workers=1) as backend:
                http = backend._cluster.scheduler.http_server
                assert http.port not in (0, 8787)
                assert http.address == "127.0.0.1"


def test_a_dask_generation_longer_than_the_timeout_goes_on_while_a_worker_is_there():
    def slow(batch, *args, **kwargs):
        import time

        time.sleep(2.5)  # longer than the timeout, each time the map checks for a worker
        return [None] * len(batch)

    with _dask_backend(slow, workers=1, timeout=1.0) as backend:
        assert backend.map(_genes(2)) == [None, None]
