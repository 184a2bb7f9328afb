"""Where samples run: a local process pool (default) or a Dask cluster.

A job is ``(xml, spec, samples, values)``: one or more samples run together by one worker call
(a batch, ``worker.evaluate_batch``), which returns one row per sample.
"""

from __future__ import annotations

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.experiments.parallel import ignore_sigint as _ignore_sigint
from microlathe_sim.experiments.parallel import sigint_blocked as _sigint_blocked


# -- execution -----------------------------------------------------------------------------------
class LocalRunner:
    """Local process pool with bounded in-flight work; survives a worker that dies."""

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp
        import os
        from concurrent.futures import ProcessPoolExecutor

        self.workers = workers
        self._make = lambda: ProcessPoolExecutor(max_workers=workers,
                                                 mp_context=mp.get_context("spawn"),
                                                 initializer=worker_init,
                                                 initargs=(os.getpid(),))
        with _sigint_blocked():
            self.pool = self._make()

    def _submit(self, fn, *job):
        # the pool starts its worker processes inside submit(): they inherit SIGINT blocked,
        # so a Ctrl-C while they are still importing prints nothing there (Python installs
        # its KeyboardInterrupt handler only where SIGINT is left at its default)
        with _sigint_blocked():
            return self.pool.submit(fn, *job)

    def run(self, fn, jobs, on_result):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        queue = list(jobs)
        inflight: dict = {}
        while queue or inflight:
            while queue and len(inflight) < 2 * self.workers:
                job = queue.pop(0)
                inflight[self._submit(fn, *job)] = job
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            suspects = []
            for fut in done:
                job = inflight.pop(fut)
                try:
                    on_result(fut.result())
                except BrokenProcessPool:
                    suspects.append(job)
            if not suspects:
                continue
            # a worker died: every job in flight may be the one that killed it
            suspects += list(inflight.values())
            inflight.clear()
            self._restart()
            for job in _singles(suspects):  # one sample at a time, to find the culprit
                try:
                    on_result(self._submit(fn, *job).result())
                except BrokenProcessPool:
                    on_result(_died(job))
                    self._restart()

    def _restart(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        with _sigint_blocked():
            self.pool = self._make()

    def close(self, cancel: bool = False) -> None:
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


WATCH_PARENT_S = 0.5
"""How often a local worker checks that the study's main process is still alive."""


def worker_init(parent_pid: int) -> None:
    """A local worker's start: Ctrl-C left to the main process, and a watch on that process:
    when it is gone (killed, even by SIGKILL, which it cannot pass on) the worker ends too,
    within :data:`WATCH_PARENT_S`, instead of idling on the pool's queue."""
    import os
    import threading
    import time

    _ignore_sigint()

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(WATCH_PARENT_S)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


NO_WORKER = "no Dask worker alive"  # the error of a sample that never ran for want of workers
LOST = "Dask scheduler lost"  # the error of a study whose scheduler went away: rerun by --resume


class DaskRunner:
    """Samples on a Dask cluster. When no worker is alive for ``worker_timeout_s``, the study
    stops: the samples not finished are recorded as failed (the error says why) and
    :class:`NoWorkers` is raised once they are saved."""

    poll_s = 0.5

    def __init__(self, address: str, worker_timeout_s: float = 60.0) -> None:
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - optional extra
            raise MicrolatheError("--scheduler needs dask.distributed: pip install "
                                  "'microlathe[dask]'") from None
        self.address = address
        self.worker_timeout_s = worker_timeout_s
        _quiet_dask()
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            raise MicrolatheError(f"--scheduler {address}: cannot connect "
                                  f"({' '.join(str(err).split())[:120]})") from None
        self.workers = max(1, self._alive())

    def _alive(self) -> int:
        try:
            return len(self.client.nthreads())
        except (OSError, TimeoutError):  # the scheduler itself is gone
            return 0

    def run(self, fn, jobs, on_result):
        import time

        from distributed import as_completed

        futures = {self.client.submit(fn, *job, pure=False): job for job in jobs}
        pending = set(futures)
        ac = as_completed(futures)
        alone_since = None
        while pending:
            batch = ac.next_batch(block=False)
            for fut in batch:
                job = futures[fut]
                try:
                    rows = fut.result()
                except Exception as err:  # noqa: BLE001 - a worker died (KilledWorker) or similar
                    if self._lost(err):
                        break  # this job and the others pending: not run, no row written
                    rows = _died(job, f"{type(err).__name__}: {err}")
                pending.discard(fut)
                on_result(rows)
            if pending and self._lost():
                lost = sum(len(futures[fut][2]) for fut in pending)
                raise SchedulerLost(f"{LOST} at {self.address}: {lost} samples not run (no row "
                                    "written); start the scheduler and run again with --resume "
                                    "to run them")
            if batch or not pending:
                alone_since = None
                continue
            if self._alive():
                alone_since = None
            else:
                alone_since = alone_since or time.monotonic()
                if time.monotonic() - alone_since >= self.worker_timeout_s:
                    why = f"{NO_WORKER} at {self.address} for {self.worker_timeout_s:g} s"
                    self.client.cancel(list(pending))
                    for fut in sorted(pending, key=lambda f: futures[f][2][0]):
                        on_result(_died(futures[fut], why))
                    lost = sum(len(futures[fut][2]) for fut in pending)
                    raise NoWorkers(f"{why} (--worker-timeout): {lost} samples not "
                                    "run, recorded as failed")
            time.sleep(self.poll_s)

    def _lost(self, err: BaseException | None = None) -> bool:
        """True when the scheduler is gone: the client no longer running, or a future
        cancelled under it (its connection lost)."""
        import concurrent.futures

        if self.client.status not in ("running", "newly-created"):
            return True
        return err is not None and isinstance(err, concurrent.futures.CancelledError)

    def close(self, cancel: bool = False) -> None:
        if self.client.status != "closed":
            try:
                self.client.close(timeout=5)
            except Exception:  # noqa: BLE001 - a scheduler already gone: nothing to close
                pass


def _quiet_dask() -> None:
    """dask.distributed's and asyncio's log lines (a lost connection's tracebacks) kept off the
    terminal: what they mean is the study's own one line."""
    import logging

    names = [n for n in list(logging.root.manager.loggerDict)
             if n.split(".")[0] in ("distributed", "asyncio", "tornado")]
    for name in {"distributed", "asyncio", "tornado", *names}:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


class SchedulerLost(MicrolatheError):
    """The Dask scheduler went away mid-study: the samples finished are saved, the others have
    no row, so --resume runs them (exit code 3)."""

    exit_code = 3


class NoWorkers(MicrolatheError):
    """The Dask cluster had no worker for the configured time; what finished is saved."""


def _died(job, why: str = "worker died while running this sample") -> list[dict]:
    """The rows of a job whose worker died: every sample of it failed with ``why``."""
    xml, spec, samples, values = job
    rows = []
    for sample, vals in zip(samples, values, strict=True):
        out = {"sample": sample, **vals, "status": "failed", "error": why,
               "wall_s": float("nan")}
        for m in spec["metrics"]:
            out[m] = float("nan")
        rows.append(out)
    return rows


def _singles(jobs):
    """Jobs of several samples (a batch) split into jobs of one sample each."""
    for xml, spec, samples, values in jobs:
        for sample, vals in zip(samples, values, strict=True):
            yield xml, spec, [sample], [vals]
