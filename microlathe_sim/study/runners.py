"""Where samples run: a local process pool (default) or a Dask cluster.
"""

from __future__ import annotations

from microlathe_sim.errors import MicrolatheError


# -- execution -----------------------------------------------------------------------------------
class LocalRunner:
    """Local process pool with bounded in-flight work; survives a worker that dies."""

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.workers = workers
        self._make = lambda: ProcessPoolExecutor(max_workers=workers,
                                                 mp_context=mp.get_context("spawn"),
                                                 initializer=_ignore_sigint)
        self.pool = self._make()

    def run(self, fn, jobs, on_result):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        queue = list(jobs)
        inflight: dict = {}
        while queue or inflight:
            while queue and len(inflight) < 2 * self.workers:
                job = queue.pop(0)
                inflight[self.pool.submit(fn, *job)] = job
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
            for job in suspects:  # one at a time, to find the culprit
                try:
                    on_result(self.pool.submit(fn, *job).result())
                except BrokenProcessPool:
                    on_result(_died(job))
                    self._restart()

    def _restart(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.pool = self._make()

    def close(self, cancel: bool = False) -> None:
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


class DaskRunner:
    def __init__(self, address: str) -> None:
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - optional extra
            raise MicrolatheError("--scheduler needs dask.distributed: pip install "
                                  "'microlathe[dask]'") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as err:
            raise MicrolatheError(f"--scheduler {address}: cannot connect ({err})") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def run(self, fn, jobs, on_result):
        from distributed import as_completed

        futures = {self.client.submit(fn, *job, pure=False): job for job in jobs}
        for fut in as_completed(futures):
            job = futures[fut]
            try:
                on_result(fut.result())
            except Exception as err:  # noqa: BLE001 - a worker died (KilledWorker) or similar
                on_result(_died(job, f"{type(err).__name__}: {err}"))

    def close(self, cancel: bool = False) -> None:
        self.client.close()


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the main process, which stops the study in order."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _died(job, why: str = "worker died while running this sample") -> dict:
    xml, spec, sample, values = job
    out = {"sample": sample, **values, "status": "failed", "error": why, "wall_s": float("nan")}
    for m in spec["metrics"]:
        out[m] = float("nan")
    return out
