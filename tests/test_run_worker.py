"""A pool worker of `aptmd run --jobs` under Ctrl-C and SIGTERM: a step unwinds, its temporary
files go, and a second signal cannot cut the clean-up short (pipeline.stages.worker)."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from pipeline.atomic import atomic_path
from pipeline.stages import worker

CTX = multiprocessing.get_context("fork")


def _slow_to_clean_up_step(folder: Path) -> None:
    """Writes an output, then waits; being interrupted, it takes 0.5 s to clean up."""
    with atomic_path(folder / "out.parquet") as tmp:
        tmp.write_bytes(b"partial")
        (folder / "ready").touch()
        try:
            time.sleep(30)
        finally:
            time.sleep(0.5)


def _worker(folder: Path, install: bool = True) -> None:
    if install:
        worker.init()
    worker.call(_slow_to_clean_up_step, folder)


def _start(folder: Path, target: Any = _worker, *args: Any) -> multiprocessing.Process:
    """Start ``target(folder, *args)`` in a forked process; return once it made folder/ready."""
    proc = CTX.Process(target=target, args=(folder, *args))
    proc.start()
    deadline = time.monotonic() + 10
    while not (folder / "ready").exists():
        assert time.monotonic() < deadline and proc.is_alive(), "the worker did not get ready"
        time.sleep(0.01)
    return proc


def _leftovers(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name != "ready"]


@pytest.mark.parametrize("install", [True, False], ids=["aptmd worker", "default handlers"])
def test_sigterm_during_the_clean_up_after_ctrl_c_waits_for_it(
    tmp_path: Path, install: bool
) -> None:
    """What the pool does when a worker has died (the out-of-memory killer, say) while the
    others unwind from Ctrl-C: SIGTERM to them. The clean-up finishes, then the worker ends
    with 143."""
    proc = _start(tmp_path, _worker, install)
    os.kill(proc.pid, signal.SIGINT)
    time.sleep(0.1)  # inside the step's clean-up
    os.kill(proc.pid, signal.SIGTERM)
    proc.join(10)
    if install:
        assert proc.exitcode == worker.TERMINATED
        assert _leftovers(tmp_path) == []
    else:  # the failure this guards against: killed mid clean-up, its temporary file left
        assert proc.exitcode == -signal.SIGTERM
        assert [p.suffix for p in _leftovers(tmp_path)] == [".tmp"]


@pytest.mark.parametrize("signum", worker.STOPS, ids=lambda s: signal.Signals(s).name)
def test_a_stop_signal_unwinds_a_running_step_and_ends_the_worker(
    tmp_path: Path, signum: int
) -> None:
    """SIGTERM, or SIGHUP when the terminal closes: the step's temporary file goes."""
    proc = _start(tmp_path)
    os.kill(proc.pid, signum)
    proc.join(10)
    assert proc.exitcode == worker.TERMINATED
    assert _leftovers(tmp_path) == []


def _stopped_before_its_writer_enters_its_clean_up(folder: Path) -> None:
    """A writer whose file exists but whose ``with`` block has not begun (as a signal finds a
    ``RunWriter`` between its ``atomic_path`` and its own ``__enter__``'s end)."""
    writer = atomic_path(folder / "out.parquet")
    writer.__enter__()
    (folder / "ready").touch()
    time.sleep(30)


def _worker_of(step: Any) -> Any:
    def run(folder: Path) -> None:
        worker.init()
        worker.call(step, folder)

    return run


def test_a_stopped_worker_removes_a_temporary_file_its_writer_left_suspended(
    tmp_path: Path,
) -> None:
    """The worker ends with ``os._exit``, where a suspended writer's clean-up never runs: the
    temporary file goes all the same."""
    proc = _start(tmp_path, _worker_of(_stopped_before_its_writer_enters_its_clean_up))
    os.kill(proc.pid, signal.SIGHUP)
    proc.join(10)
    assert proc.exitcode == worker.TERMINATED
    assert _leftovers(tmp_path) == []


def _idle_for_a_second(folder: Path) -> None:
    worker.init()
    worker.call(lambda p: p.touch(), folder / "first-step-ran")
    (folder / "ready").touch()  # after the step: the signal finds the worker idle
    time.sleep(1)
    try:
        worker.call(lambda p: p.touch(), folder / "next-step-ran")
    except KeyboardInterrupt:
        os._exit(7)


def test_an_idle_worker_ends_at_once_on_sigterm(tmp_path: Path) -> None:
    proc = _start(tmp_path, _idle_for_a_second)
    started = time.monotonic()
    os.kill(proc.pid, signal.SIGTERM)
    proc.join(10)
    assert proc.exitcode == worker.TERMINATED and time.monotonic() - started < 5


def _interrupted_then_given_a_step(folder: Path) -> None:
    worker.init()
    try:
        worker.call(_slow_to_clean_up_step, folder)
    except KeyboardInterrupt:
        pass
    try:  # what the pool had already queued for this worker
        worker.call(lambda p: p.touch(), folder / "next-step-ran")
    except KeyboardInterrupt:
        os._exit(7)


def test_after_ctrl_c_a_worker_starts_no_further_step(tmp_path: Path) -> None:
    """Ctrl-C stops a run within a second, not after the steps already queued to the pool."""
    proc = _start(tmp_path, _interrupted_then_given_a_step)
    os.kill(proc.pid, signal.SIGINT)
    proc.join(10)
    assert proc.exitcode == 7
    assert _leftovers(tmp_path) == []  # its output unwritten, the next step not run


def test_ctrl_c_leaves_an_idle_worker_to_the_pool_shutdown(tmp_path: Path) -> None:
    """An idle worker neither dies of Ctrl-C (a dead worker breaks the pool, which then
    SIGTERMs the others) nor starts a step afterwards."""
    proc = _start(tmp_path, _idle_for_a_second)
    os.kill(proc.pid, signal.SIGINT)
    proc.join(10)
    assert proc.exitcode == 7
    assert [p.name for p in _leftovers(tmp_path)] == ["first-step-ran"]
