"""Running a study: the spec's samples on a runner, durable results, resume, the analysis.
"""

from __future__ import annotations

import time
from pathlib import Path

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.servo import dumps
from microlathe_sim.study.analysis import analyse
from microlathe_sim.study.plots import plot_grid, plot_indices
from microlathe_sim.study.runners import NO_WORKER, DaskRunner, LocalRunner, NoWorkers
from microlathe_sim.study.sampling import sample_matrix
from microlathe_sim.study.spec import StudySpec
from microlathe_sim.study.store import ResultsWriter, read_results, write_indices
from microlathe_sim.study.worker import evaluate_batch

BATCH_SAMPLES = 4
"""Samples a worker runs together (``mujoco.batch.Batch``; ``run_study(batch=...)``)."""


def run_study(spec: StudySpec, out_dir: Path, *, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, progress: bool = True,
              machine_xml: str | None = None, worker_timeout_s: float = 60.0,
              batch: int = BATCH_SAMPLES) -> dict:
    """Run (or resume) a study; write results.csv, indices.csv, the plot and summary.json.

    Raises :class:`StudyInterrupted` on Ctrl-C and :class:`StudyIncomplete` when a Dask cluster
    has had no worker for ``worker_timeout_s`` or when every sample failed; in each case what
    was computed is saved first. ``batch``: samples per worker call, run together on one
    ``mujoco.batch.Batch`` (1: one at a time); the rows are the same either way."""
    if batch < 1:
        raise MicrolatheError(f"batch must be at least 1, got {batch}")

    # the cluster is reached before the folder is touched: an unreachable scheduler leaves
    # nothing behind
    dask = DaskRunner(scheduler, worker_timeout_s) if scheduler else None
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        lock = _lock(out_dir)
        try:
            return _run_locked(spec, out_dir, workers=workers, dask=dask, resume=resume,
                               progress=progress, machine_xml=machine_xml, batch=batch)
        finally:
            lock.close()  # releases the lock; a crashed study's lock is released by the kernel
    finally:
        if dask is not None:
            dask.close()


LOCK_FILE = ".study.lock"


def _lock(out_dir: Path):
    """An exclusive lock on the study folder: two studies, or two resumes, cannot interleave
    their rows in one results.csv. ``flock`` dies with its process, so a crash leaves no
    stale lock behind."""
    import fcntl
    import os

    f = open(out_dir / LOCK_FILE, "a+")  # noqa: SIM115 - held for the study's lifetime
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise MicrolatheError(f"--out {out_dir} is in use by a running study (process "
                              f"{holder}); wait for it or choose another --out") from None
    f.seek(0)
    f.truncate()
    f.write(str(os.getpid()))
    f.flush()
    return f


def _has_rows(results_path: Path) -> bool:
    """True when results.csv holds at least one sample (a header alone, left by a study that
    failed before its first sample, e.g. an unreachable scheduler, does not count)."""
    with open(results_path, "rb") as f:
        return sum(1 for line in f if line.strip()) > 1


def _run_locked(spec: StudySpec, out_dir: Path, *, workers, dask, resume, progress,
                machine_xml, batch=BATCH_SAMPLES) -> dict:
    from microlathe_sim.experiments.parallel import Progress, default_workers
    from microlathe_sim.machine import Machine

    results_path = out_dir / "results.csv"
    spec_copy = out_dir / "spec.toml"
    if resume:
        if spec_copy.exists() and spec_copy.read_text() != spec.text:
            raise MicrolatheError(f"{spec.path} differs from the spec this study started with "
                                  f"({spec_copy}); resume with that spec or use another --out")
    elif results_path.exists() and _has_rows(results_path):
        raise MicrolatheError(f"{results_path} already holds results: run again with --resume "
                              "to finish that study, or choose another --out")
    rows = sample_matrix(spec)
    # a sample that never ran for want of a Dask worker is run again by --resume (its new row,
    # later in results.csv, is the one that counts)
    done = ({i: r for i, r in read_results(results_path, spec).items()
             if not r["error"].startswith(NO_WORKER)} if resume else {})
    # written only once every check has passed: a refused study leaves the folder as it was
    spec_copy.write_text(spec.text)
    if not resume and results_path.exists():
        results_path.unlink()  # a header alone, from a study that never ran a sample
    todo = [i for i in range(len(rows)) if i not in done]
    xml = machine_xml or Machine.load().xml
    wspec = spec.for_worker()
    executor = dask or LocalRunner(workers or default_workers())
    # batches small enough that every worker gets some (and a Ctrl-C loses little)
    size = max(1, min(batch, -(-len(todo) // max(1, executor.workers))))
    chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
    jobs = [(xml, wspec, c, [rows[i] for i in c]) for c in chunks]
    writer = ResultsWriter(results_path, spec)
    bar = Progress(len(todo), prefix="study ", enabled=progress)
    t0 = time.perf_counter()
    counts = {"ok": 0, "failed": 0}

    def on_result(batch_rows: list[dict]) -> None:
        for row in batch_rows:
            writer.write(row)
            counts[row["status"]] = counts.get(row["status"], 0) + 1
            bar.step(f"sample {row['sample']} {row['status']}")

    interrupted = False
    try:
        if jobs:
            executor.run(evaluate_batch, jobs, on_result)
    except KeyboardInterrupt:
        interrupted = True
    except NoWorkers as err:
        interrupted = err
    finally:
        executor.close(cancel=bool(interrupted))
        writer.close()
    if isinstance(interrupted, NoWorkers):
        raise StudyIncomplete(f"{interrupted} in {results_path}; start workers and run again "
                              "with --resume to run them")
    if interrupted:
        saved = len(read_results(results_path, spec))
        raise StudyInterrupted(f"interrupted: {saved} of {len(rows)} samples saved in "
                               f"{results_path}; run again with --resume to finish")
    final = read_results(results_path, spec)
    indices = analyse(spec, rows, final)
    write_indices(out_dir / "indices.csv", indices, spec)
    plot = plot_indices(out_dir / "indices.png", indices, spec)
    extra = []
    if spec.method == "grid" and len(spec.names) == 2:
        extra.append(plot_grid(out_dir / "grid.png", spec, rows, final).name)
    status = [r["status"] for r in final.values()]
    summary = {"spec": spec.path, "method": spec.method, "samples_total": len(rows),
               "samples_ok": status.count("ok"), "samples_failed": status.count("failed"),
               "ran_now": len(todo), "resumed_from": len(done), "batch": size,
               "executor": f"dask {dask.address}" if dask else f"local x{executor.workers}",
               "wall_s": time.perf_counter() - t0, "indices": indices,
               "files": ["results.csv", "indices.csv", plot.name, *extra, "summary.json",
                         "spec.toml"]}
    (out_dir / "summary.json").write_text(dumps(summary, indent=2))
    if rows and summary["samples_ok"] == 0:
        first = min(final.values(), key=lambda r: int(r["sample"]))
        raise StudyIncomplete(f"every sample failed ({len(final)} of {len(rows)}), the first "
                              f"with: {first['error']}; see {results_path}")
    return summary


class StudyInterrupted(MicrolatheError):
    """Ctrl-C: what finished is saved; --resume finishes the rest (exit code 130)."""

    exit_code = 130
    label = ""


class StudyIncomplete(MicrolatheError):
    """The study ran but gave nothing usable (every sample failed) or stopped for want of Dask
    workers; results.csv and, when the study ended, summary.json are written (exit code 3)."""

    exit_code = 3
