"""Where the steps of a wave run: serially, in a process pool, or on a Dask cluster.

A mapper takes the function that runs a step and the wave's steps, and yields each step with
its outcome (the result, or the exception it raised) as steps end; steps that become ready
meanwhile can be added to the wave. The pool's workers are forked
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
from typing import Any, Protocol

from pipeline.errors import StageError
from pipeline.stages import worker
from pipeline.stages.plan import Step


class Steps(Protocol):
    """The steps of one wave as they run: iterate for each step with its outcome (the result,
    or the exception it raised) as steps end; ``add`` a step that became ready meanwhile (it
    is yielded too, before the iteration ends), ahead of the steps still waiting when
    ``first``."""

    def __iter__(self) -> Iterator[tuple[Step, Any]]: ...

    def add(self, step: Step, first: bool = False) -> None: ...


Mapper = Callable[[Callable[[Step], Any], list[Step]], Steps]


class _Serial:
    """Each step in this process, in order."""

    def __init__(self, fn: Callable[[Step], Any], steps: list[Step]) -> None:
        self.fn, self.pending = fn, deque(steps)

    def add(self, step: Step, first: bool = False) -> None:
        if first:
            self.pending.appendleft(step)
        else:
            self.pending.append(step)

    def __iter__(self) -> Iterator[tuple[Step, Any]]:
        while self.pending:
            step = self.pending.popleft()
            try:
                yield step, self.fn(step)
            except Exception as exc:  # recorded against its campaign, the others go on
                yield step, exc


class _Futures:
    """The steps as futures of a Dask cluster (its workers are up already), yielded as they
    end."""

    def __init__(
        self,
        submit: Callable[[Callable[[Step], Any], Step], Any],
        as_completed: Any,
        fn: Callable[[Step], Any],
        steps: list[Step],
    ) -> None:
        self.submit, self.fn = submit, fn
        self.futures: dict[Any, Step] = {}
        self.refused: deque[tuple[Step, BaseException]] = deque()
        self.ending = as_completed()
        for step in steps:
            self.add(step)

    def add(self, step: Step, first: bool = False) -> None:  # the cluster orders its work
        try:
            future = self.submit(self.fn, step)
        except Exception as exc:  # a broken pool (a worker died) takes no more work
            self.refused.append((step, exc))
            return
        self.futures[future] = step
        self.ending.add(future)

    def __iter__(self) -> Iterator[tuple[Step, Any]]:
        while self.refused or not self.ending.is_empty():
            if self.refused:
                yield self.refused.popleft()
                continue
            future = next(self.ending)
            step = self.futures.pop(future)
            try:
                yield step, future.result()
            except Exception as exc:  # recorded against its campaign, the others go on
                yield step, exc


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
            yield partial(_Futures, lambda fn, s: client.submit(fn, s, pure=False), as_completed)
        return
    if jobs <= 1:
        yield _Serial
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

    def __call__(self, fn: Callable[[Step], Any], steps: list[Step]) -> Steps:
        return _PoolSteps(self, fn, steps)


class _PoolSteps:
    """One wave's steps on a :class:`_Helped` pool. ``waiting`` counts the steps not yet
    handed out; the feed thread holds a place while it waits for one. A pool step's place is
    given back once its outcome has been taken and the steps it made ready added (so that the
    feed hands out the one that goes first), or at once while this process runs a step of its
    own and takes no outcome."""

    def __init__(self, helped: _Helped, fn: Callable[[Step], Any], steps: list[Step]) -> None:
        self.helped, self.fn = helped, fn
        self.pending = deque(steps)
        self.count = len(steps)  # steps of this wave, yielded or not
        self.waiting = threading.Semaphore(len(steps))
        self.places = threading.Semaphore(helped.jobs)
        self.ended: queue.SimpleQueue[tuple[Step, Any, bool]] = queue.SimpleQueue()
        self.closed = threading.Event()
        self.feeding = False
        self.lock = threading.Lock()
        self.here = False  # this process is running a step itself

    def add(self, step: Step, first: bool = False) -> None:
        if first:
            self.pending.appendleft(step)
        else:
            self.pending.append(step)
        self.count += 1
        self.waiting.release()
        self._feed()

    def _feed(self) -> None:
        if not self.feeding:
            self.feeding = True
            threading.Thread(target=self._hand_out, name="aptmd-pool-feed", daemon=True).start()

    def _done(self, step: Step, future: Any) -> None:
        with self.lock:
            freed = self.here  # nobody takes outcomes while this process runs a step
            if freed:
                self.places.release()
        self.ended.put((step, future, freed))

    def _hand_out(self) -> None:
        self.helped.start()
        while True:
            self.places.acquire()
            self.waiting.acquire()
            if self.closed.is_set():  # the wave is over, or interrupted
                self.places.release()
                return
            step = self.pending.popleft()
            try:
                future = self.helped.pool.submit(worker.call, self.fn, step)
            except Exception as exc:  # a broken pool (a worker died) takes no more work
                self._done(step, exc)
                continue
            future.add_done_callback(partial(self._done, step))

    def __iter__(self) -> Iterator[tuple[Step, Any]]:
        if self.count:
            self._feed()
        yielded = 0
        try:
            while yielded < self.count:
                yielded += 1
                step = self._step_here()
                if step is not None:
                    try:
                        outcome = self.fn(step)
                    except Exception as exc:  # recorded against its campaign
                        outcome = exc
                    finally:
                        with self.lock:
                            self.here = False
                        self.places.release()
                    yield step, outcome
                    continue
                step, outcome, freed = self.ended.get()
                if not isinstance(outcome, BaseException):
                    try:
                        outcome = outcome.result()
                    except Exception as exc:  # recorded against its campaign
                        outcome = exc
                yield step, outcome
                if not freed:  # free once the steps its end made ready have been added, so
                    self.places.release()  # that the feed hands out the one to go first
        finally:  # the feed hands out nothing more, and stops waiting for steps
            self.closed.set()
            self.waiting.release()

    def _step_here(self) -> Step | None:
        """The next step, with a place, for this process to run while the pool starts."""
        with self.lock:
            if self.helped.up.is_set() or not self.places.acquire(blocking=False):
                return None
            if not self.waiting.acquire(blocking=False):
                self.places.release()
                return None
            self.here = True
            return self.pending.popleft()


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
