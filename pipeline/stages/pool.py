"""Where the steps of a wave run: serially, in a process pool, or on a Dask cluster.

A mapper takes the function that runs a step and the wave's steps, and yields each step with
its outcome (the result, or the exception it raised) as steps end. The pool's workers are forked
by a fork server that imports their libraries once (``worker_imports``) and take signals as
``worker`` says; on Windows they are spawned fresh interpreters. While the fork server imports,
this process runs the first steps itself.
"""

from __future__ import annotations

import queue
import threading
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from functools import partial
from typing import Any

from pipeline.errors import StageError
from pipeline.stages import worker
from pipeline.stages.plan import Step

Mapper = Callable[[Callable[[Step], Any], list[Step]], Iterator[tuple[Step, Any]]]


def _serial(fn: Callable[[Step], Any], steps: list[Step]) -> Iterator[tuple[Step, Any]]:
    for step in steps:
        try:
            yield step, fn(step)
        except Exception as exc:  # recorded against its campaign, the others go on
            yield step, exc


def _as_they_finish(
    submit: Callable[[Callable[[Step], Any], Step], Any], as_completed: Callable[[Any], Any]
) -> Mapper:
    """A mapper over a Dask cluster's futures, yielding as steps end (the cluster's workers
    are up already)."""

    def mapper(fn: Callable[[Step], Any], steps: list[Step]) -> Iterator[tuple[Step, Any]]:
        futures = {}
        for step in steps:
            try:
                futures[submit(fn, step)] = step
            except Exception as exc:  # a broken pool (a worker died) takes no more work
                yield step, exc
        for future in as_completed(futures):
            try:
                yield futures[future], future.result()
            except Exception as exc:  # recorded against its campaign, the others go on
                yield futures[future], exc

    return mapper


@contextmanager
def executor(jobs: int = 1, scheduler: str | None = None) -> Iterator[Mapper]:
    """A mapper over steps: serial, a process pool of ``jobs`` workers, or a Dask cluster."""
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise StageError("--scheduler needs Dask: pip install 'aptmd[dask]'") from None
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise StageError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None
        with client:
            yield _as_they_finish(lambda fn, s: client.submit(fn, s, pure=False), as_completed)
        return
    if jobs <= 1:
        yield _serial
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with _single_threaded_workers():
        if "forkserver" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("forkserver")
            _start_forkserver(ctx)
        else:  # Windows: fresh interpreters, each importing what its steps need
            ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=worker.init)
        try:
            yield _Helped(pool, jobs)
        except BaseException:  # interrupted: the queued steps must not run on
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


class _Helped:
    """A mapper over a process pool of ``jobs`` workers, in which this process runs steps
    itself, one at a time, until the pool has started.

    Starting the pool takes as long as its fork server needs to import the workers'
    libraries (2-3 s), and the pool's ``submit`` waits for that. A thread (``feed``) waits
    instead and then hands the steps to the pool, while this process works on the core the
    server leaves free. ``jobs`` places bound the steps running at once, this process's
    included: its step holds one place until it ends, so the pool takes one step fewer
    meanwhile. Once the pool is up this process takes no new step.
    """

    def __init__(self, pool: Any, jobs: int) -> None:
        self.pool, self.jobs = pool, jobs
        self.up = threading.Event()
        self.starting = threading.Lock()

    def start(self) -> None:
        """Start the pool's workers, once: a ``submit`` of nothing forks each of them."""
        with self.starting:
            if not self.up.is_set():
                with suppress(Exception):  # a broken pool: the steps' own submits say so
                    for _ in range(self.jobs):
                        self.pool.submit(int)
                self.up.set()

    def __call__(self, fn: Callable[[Step], Any], steps: list[Step]) -> Iterator[tuple[Step, Any]]:
        pending = deque(steps)
        places = threading.Semaphore(self.jobs)
        ended: queue.SimpleQueue[tuple[Step, Any]] = queue.SimpleQueue()
        closed = threading.Event()

        def done(step: Step, future: Any) -> None:
            places.release()
            ended.put((step, future))

        def feed() -> None:
            self.start()
            while not closed.is_set():
                places.acquire()
                try:
                    step = pending.popleft()
                except IndexError:  # all handed out
                    places.release()
                    return
                try:
                    future = self.pool.submit(worker.call, fn, step)
                except Exception as exc:  # a broken pool (a worker died) takes no more work
                    done(step, exc)
                    continue
                future.add_done_callback(partial(done, step))

        if steps:
            threading.Thread(target=feed, name="aptmd-pool-feed", daemon=True).start()
        try:
            for _ in steps:
                step = self._step_here(pending, places)
                if step is not None:
                    try:
                        outcome = fn(step)
                    except Exception as exc:  # recorded against its campaign, the others go on
                        outcome = exc
                    finally:
                        places.release()
                    yield step, outcome
                    continue
                step, outcome = ended.get()
                if not isinstance(outcome, BaseException):
                    try:
                        outcome = outcome.result()
                    except Exception as exc:  # recorded against its campaign, the others go on
                        outcome = exc
                yield step, outcome
        finally:  # the wave is over, or interrupted: the feed hands out nothing more
            closed.set()

    def _step_here(self, pending: deque[Step], places: threading.Semaphore) -> Step | None:
        """The next step, with a place, for this process to run while the pool starts."""
        if self.up.is_set() or not places.acquire(blocking=False):
            return None
        try:
            return pending.popleft()
        except IndexError:
            places.release()
            return None


def _start_forkserver(ctx: Any) -> None:
    """Start the fork server now, with the workers' libraries (see ``worker_imports``): it
    imports them while this process plans the first waves and runs their first steps.

    It and multiprocessing's resource tracker start with SIGHUP ignored (as the tracker ignores
    SIGINT and SIGTERM itself): when the terminal closes, the workers unwind their steps and
    these helpers end with the run instead of dying noisily first."""
    import os
    import signal
    import threading
    from multiprocessing import forkserver

    ctx.set_forkserver_preload(["pipeline.stages.worker_imports"])
    os.environ[worker.RUN_PID] = str(os.getpid())  # its preload stops if this process ends
    hangup = getattr(signal, "SIGHUP", None)
    if threading.current_thread() is not threading.main_thread():
        hangup = None
    previous = signal.signal(hangup, signal.SIG_IGN) if hangup else None
    try:
        forkserver.ensure_running()  # starts the resource tracker first
    finally:
        del os.environ[worker.RUN_PID]
        if hangup:
            signal.signal(hangup, previous)


@contextmanager
def _single_threaded_workers() -> Iterator[None]:
    """One thread of numerical work per worker process: the pool already uses the cores, and
    Arrow's and OpenBLAS's own thread pools on top would oversubscribe them. Workers inherit
    the environment when the pool starts them; the parent's is restored afterwards."""
    import os

    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {name: os.environ.get(name) for name in names}
    os.environ.update(dict.fromkeys(names, "1"))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
