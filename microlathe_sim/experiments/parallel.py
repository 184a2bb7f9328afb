"""Independent simulations in worker processes, with a progress display.

Workers receive the model XML and parameter values, never compiled models: each builds its own
machine once (per process) from the XML and reuses it for every task with the same XML.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

_MACHINES: dict = {}


def worker_machine(xml: str):
    """The machine of ``xml`` in this process (built on first use)."""
    from microlathe_sim.machine import Machine

    key = hash(xml)
    if key not in _MACHINES:
        _MACHINES.clear()
        _MACHINES[key] = Machine.from_xml(xml)
    return _MACHINES[key]


class Progress:
    """A one-line progress display on stderr: count, elapsed time, ETA, the last task's label.

    On a terminal the line is redrawn in place; otherwise a line is printed per task.
    """

    def __init__(self, total: int, *, prefix: str = "", stream=None, enabled: bool = True):
        self.total, self.done, self.prefix = total, 0, prefix
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def step(self, label: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / self.done * (self.total - self.done) if self.done else 0.0
        width = 24
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        text = (f"{self.prefix}[{bar}] {self.done}/{self.total}  {elapsed:5.1f} s  "
                f"ETA {eta:4.1f} s  {label}")
        if self.tty:
            self.stream.write("\r" + text[:110].ljust(110))
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


class sigint_blocked:
    """SIGINT blocked while worker processes start: they inherit the blocked signal, so a
    Ctrl-C while they are still importing prints nothing there (their initializer then ignores
    it for good). A Ctrl-C in that moment stays pending in the main process and is delivered
    when the block ends: the study stops in order, nothing is lost."""

    def __enter__(self):
        import signal

        self._old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        return self

    def __exit__(self, *exc):
        import signal

        signal.pthread_sigmask(signal.SIG_SETMASK, self._old)
        return False


def ignore_sigint() -> None:
    """Workers leave Ctrl-C to the main process, which stops the study in order."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


BATCH_RUNS = 4
"""Runs a worker steps together on one ``mujoco.batch.Batch`` (``TaskPool.run_batched``)."""


def even_chunks(todo: list, batch: int, workers: int) -> list[list]:
    """``todo`` in batches of at most ``batch`` items, as many batches as a multiple of the
    workers and of sizes differing by at most one: every worker gets the same number of
    batches, within one item of the same share (12 items on 2 workers are 4 batches of 3,
    not 3 of 4 with one worker running two), and a Ctrl-C loses little (studies' samples,
    reproduce's runs)."""
    if not todo:
        return []
    workers, batch = max(1, workers), max(1, batch)
    n = -(-len(todo) // batch)
    n = min(len(todo), -(-n // workers) * workers)
    size, extra = divmod(len(todo), n)
    out, start = [], 0
    for k in range(n):
        end = start + size + (k < extra)
        out.append(todo[start:end])
        start = end
    return out


class TaskPool:
    """Runs independent tasks on ``workers`` processes (spawned once, reused by every batch).

    ``workers <= 1`` runs in this process (no pickling, easiest to debug). Use as a context
    manager; :meth:`run` takes ``(key, args)`` pairs and returns ``{key: fn(*args)}``.
    """

    def __init__(self, workers: int) -> None:
        self.workers = max(1, int(workers))
        self.pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> TaskPool:
        if self.workers > 1:  # workers start with Ctrl-C blocked, then ignore it (the main
            # process stops the batch in order): a Ctrl-C while they import prints nothing
            with sigint_blocked():
                self.pool = ProcessPoolExecutor(max_workers=self.workers,
                                                mp_context=mp.get_context("spawn"),
                                                initializer=ignore_sigint)
        return self

    def __exit__(self, *exc) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=exc[0] is None, cancel_futures=exc[0] is not None)

    def run(self, fn: Callable[..., Any], tasks: Iterable[tuple[str, tuple]],
            progress: Progress | None = None) -> dict[str, Any]:
        jobs = Jobs(self, progress)
        jobs.submit(fn, tasks)
        return jobs.all()

    def run_batched(self, fn_many: Callable[[list], list], tasks: Iterable[tuple[str, tuple]],
                    progress: Progress | None = None, size: int = BATCH_RUNS) -> dict[str, Any]:
        """As :meth:`run`, with ``size`` tasks to a call: ``fn_many([args, ...])`` returns
        their results in order (e.g. runs stepped together on one ``mujoco.batch.Batch``).
        The batches are small enough that every worker gets some; the progress display
        steps once per task when its batch is done."""
        jobs = Jobs(self, progress)
        jobs.submit_batched(fn_many, tasks, size)
        return jobs.all()


class Jobs:
    """Tasks on a :class:`TaskPool` submitted as soon as their arguments are known and
    collected when needed: a stage that needs only some results waits for those alone while
    the workers go on with the rest (``reproduce``: the runs that follow the identification,
    the scan's best wn's runs while the other runs go on). The pool takes tasks in the order
    submitted. With ``workers <= 1`` each task runs when submitted, in this process."""

    def __init__(self, pool: TaskPool, progress: Progress | None = None) -> None:
        self.pool = pool
        self.progress = progress
        self._pending: dict[Any, list[tuple[str, Any]]] = {}  # future: [(key, chunk position)]
        self._done: dict[str, Any] = {}
        self._order: list[str] = []

    def submit(self, fn: Callable[..., Any], tasks: Iterable[tuple[str, tuple]]) -> None:
        """``fn(*args)`` for each ``(key, args)``."""
        for key, args in tasks:
            self._order.append(key)
            self._start(fn, args, [(key, None)])

    def submit_batched(self, fn_many: Callable[[list], list], tasks: Iterable[tuple[str, tuple]],
                       size: int = BATCH_RUNS) -> None:
        """At most ``size`` tasks to a call of ``fn_many`` (it returns their results in order),
        in batches of sizes within one, the same number for every worker
        (:func:`even_chunks`)."""
        for chunk in even_chunks(list(tasks), size, self.pool.workers):
            self._order += [key for key, _ in chunk]
            self._start(fn_many, ([a for _, a in chunk],),
                        [(key, j) for j, (key, _) in enumerate(chunk)])

    def _start(self, fn, args, keys) -> None:
        if self.pool.pool is None:
            self._finish(keys, fn(*args))
            return
        with sigint_blocked():  # the pool starts its processes inside submit()
            self._pending[self.pool.pool.submit(fn, *args)] = keys

    def _finish(self, keys, result) -> None:
        if keys[0][1] is not None and len(result) != len(keys):
            raise ValueError(f"a batch of {len(keys)} tasks returned {len(result)} results")
        for key, j in keys:
            self._done[key] = result if j is None else result[j]
            if self.progress:
                self.progress.step(key)

    def result(self, key: str) -> Any:
        """The result of task ``key``, waiting for it (and for whatever finishes first)."""
        while key not in self._done:
            if not self._pending:
                raise KeyError(f"no task {key!r} was submitted")
            finished, _ = wait(self._pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                self._finish(self._pending.pop(fut), fut.result())
        return self._done[key]

    def all(self) -> dict[str, Any]:
        """Every task's result, in the order submitted, once all are done."""
        for key in self._order:
            self.result(key)
        return {key: self._done[key] for key in self._order}
