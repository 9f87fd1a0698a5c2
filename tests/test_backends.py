"""Pool workers: any Ctrl-C sequence ends the trainer quickly, and workers die with it."""

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _trainer(out):
    cmd = [sys.executable, "-m", "space_capture.cli", "train", "--workers", "2", "--generations", "50",
           "--population", "10", "--out", str(out), "--no-video", "--no-progress"]
    return subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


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


def test_two_quick_ctrl_c_end_the_pool_trainer_within_seconds(tmp_path):
    p = _trainer(tmp_path / "run")
    kids = _wait_for_workers(p, tmp_path / "run")
    os.killpg(p.pid, signal.SIGINT)
    time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    assert p.wait(timeout=15) == 130
    time.sleep(1.0)
    assert not any(_alive(k) for k in kids)


def test_workers_die_with_a_killed_trainer(tmp_path):
    p = _trainer(tmp_path / "run")
    kids = _wait_for_workers(p, tmp_path / "run")
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=5)
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.1)
    assert not any(_alive(k) for k in kids)
