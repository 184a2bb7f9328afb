"""Running a study: the spec's samples on a runner, durable results, resume, the analysis.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.files import kind, output_file, replace_text
from microlathe_sim.servo import dumps
from microlathe_sim.study.analysis import analyse
from microlathe_sim.study.plots import plot_grid, plot_indices
from microlathe_sim.study.runners import (
    NO_WORKER,
    DaskRunner,
    LocalRunner,
    NoWorkers,
    SchedulerLost,
)
from microlathe_sim.study.sampling import sample_matrix
from microlathe_sim.study.spec import StudySpec
from microlathe_sim.study.store import (
    Results,
    ResultsLost,
    ResultsWriter,
    check_results,
    read_results,
    write_indices,
)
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
    from microlathe_sim.machine import Machine

    rows = sample_matrix(spec)
    xml = machine_xml or Machine.load().xml
    # every check before anything is written: a refused study leaves the folder byte for byte
    # as it was (no lock file, no spec.toml, results.csv untouched)
    _refuse_if_busy(out_dir)
    _check_folder(spec, out_dir, resume, rows, xml)
    # the cluster is reached before the folder is touched: an unreachable scheduler leaves
    # nothing behind
    dask = DaskRunner(scheduler, worker_timeout_s) if scheduler else None
    try:
        created = not out_dir.exists()
        out_dir.mkdir(parents=True, exist_ok=True)
        lock_new = kind(out_dir / LOCK_FILE) == "missing"
        lock = _lock(out_dir)
        try:
            try:  # again under the lock: another study may have written meanwhile
                checked = _check_folder(spec, out_dir, resume, rows, xml)
            except MicrolatheError:
                _undo(out_dir, created, lock_new)
                raise
            return _run_locked(spec, out_dir, workers=workers, dask=dask, resume=resume,
                               progress=progress, xml=xml, rows=rows, checked=checked,
                               batch=batch)
        finally:
            lock.close()  # releases the lock; a crashed study's lock is released by the kernel
    finally:
        if dask is not None:
            dask.close()


LOCK_FILE = ".study.lock"
MODEL_FILE = "model.sha256"
"""The digest of the machine's XML the study runs on: --resume refuses another model."""
OUTPUTS = ("results.csv", "spec.toml", MODEL_FILE, "indices.csv", "indices.png", "grid.png",
           "summary.json", LOCK_FILE)


def _undo(out_dir: Path, created: bool, lock_new: bool) -> None:
    """What a study refused under its lock had created: the lock file, the folder."""
    if lock_new:
        (out_dir / LOCK_FILE).unlink(missing_ok=True)
    if created:
        try:
            out_dir.rmdir()
        except OSError:
            pass


def _refuse_if_busy(out_dir: Path) -> None:
    """One error if a running study holds ``out_dir``'s lock (the lock file is only read)."""
    import fcntl

    path = out_dir / LOCK_FILE
    if kind(path) != "file":
        return
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return
    with os.fdopen(fd, "rb") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            holder = f.read(40).decode("ascii", "replace").strip() or "another process"
            raise MicrolatheError(f"--out {out_dir} is in use by a running study (process "
                                  f"{holder}); wait for it or choose another --out") from None


def _digest(xml: str) -> str:
    import hashlib

    return hashlib.sha256(xml.encode()).hexdigest()


def _check_folder(spec: StudySpec, out_dir: Path, resume: bool, rows: list[dict],
                  xml: str) -> Results:
    """The study folder checked, nothing written: its files are regular files (no folder, link
    or FIFO in their place), results.csv is whole and this spec's, and a resume continues the
    same spec on the same model."""
    if kind(out_dir) == "missing":
        return Results()
    if not out_dir.is_dir():
        raise MicrolatheError(f"--out {out_dir} exists and is not a folder")
    for name in OUTPUTS:
        output_file(out_dir / name, "study file")
    results_path = out_dir / "results.csv"
    checked = check_results(results_path, spec, rows)
    if not checked.rows:
        return checked
    if not resume:
        raise MicrolatheError(f"{results_path} already holds results: run again with --resume "
                              "to finish that study, or choose another --out")
    spec_copy, model = out_dir / "spec.toml", out_dir / MODEL_FILE
    if not spec_copy.exists():
        raise MicrolatheError(f"{spec_copy} is missing: nothing says which spec the results in "
                              f"{results_path} are of; choose another --out")
    if spec_copy.read_bytes() != spec.text.encode():
        raise MicrolatheError(f"{spec.path} differs from the spec this study started with "
                              f"({spec_copy}); resume with that spec or use another --out")
    if not model.exists():
        raise MicrolatheError(f"{model} is missing: nothing says which model the results in "
                              f"{results_path} were run on; choose another --out")
    if model.read_bytes().strip() != _digest(xml).encode():
        raise MicrolatheError(f"{out_dir} was run on another model (--model) than this one "
                              f"({model}); resume with that model or use another --out")
    return checked


def _lock(out_dir: Path):
    """An exclusive lock on the study folder: two studies, or two resumes, cannot interleave
    their rows in one results.csv. ``flock`` dies with its process, so a crash leaves no
    stale lock behind. The lock file is opened without following a symbolic link."""
    import fcntl

    try:
        fd = os.open(out_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC,
                     0o644)
    except OSError as err:
        raise MicrolatheError(f"{out_dir / LOCK_FILE}: cannot open the study's lock "
                              f"({err.strerror or err})") from None
    f = os.fdopen(fd, "r+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read(40).strip() or "another process"
        f.close()
        raise MicrolatheError(f"--out {out_dir} is in use by a running study (process "
                              f"{holder}); wait for it or choose another --out") from None
    f.seek(0)
    f.truncate()
    f.write(str(os.getpid()))
    f.flush()
    return f


def _run_locked(spec: StudySpec, out_dir: Path, *, workers, dask, resume, progress,
                xml, rows, checked: Results, batch=BATCH_SAMPLES) -> dict:
    from microlathe_sim.experiments.parallel import Progress, default_workers, even_chunks

    results_path = out_dir / "results.csv"
    # a sample that never ran for want of a Dask worker is run again by --resume (its new row,
    # later in results.csv, is the one that counts)
    done = ({i: r for i, r in checked.rows.items() if not r["error"].startswith(NO_WORKER)}
            if resume else {})
    # written only once every check has passed: a refused study leaves the folder as it was
    for name, text in (("spec.toml", spec.text), (MODEL_FILE, _digest(xml) + "\n")):
        if kind(out_dir / name) == "missing" or (out_dir / name).read_bytes() != text.encode():
            replace_text(out_dir / name, text)
    todo = [i for i in range(len(rows)) if i not in done]
    wspec = spec.for_worker()
    executor = dask or LocalRunner(workers or default_workers())
    chunks = even_chunks(todo, batch, executor.workers)
    size = max((len(c) for c in chunks), default=1)  # summary.json's "batch": the largest
    jobs = [(xml, wspec, c, [rows[i] for i in c]) for c in chunks]
    writer = ResultsWriter(results_path, spec, checked)
    bar = Progress(len(todo), prefix="study ", enabled=progress)
    t0 = time.perf_counter()

    def on_result(batch_rows: list[dict]) -> None:
        for row in batch_rows:
            writer.write(row)
            bar.step(f"sample {row['sample']} {row['status']}")

    stopped: BaseException | bool = False
    try:
        if jobs:
            executor.run(evaluate_batch, jobs, on_result)
    except KeyboardInterrupt:
        stopped = True
    except (NoWorkers, ResultsLost, SchedulerLost) as err:
        stopped = err
    finally:
        executor.close(cancel=bool(stopped))
        writer.close()
    if isinstance(stopped, ResultsLost | SchedulerLost):
        raise stopped
    if isinstance(stopped, NoWorkers):
        raise StudyIncomplete(f"{stopped} in {results_path}; start workers and run again "
                              "with --resume to run them")
    if stopped:
        saved = len(read_results(results_path, spec, rows))
        raise StudyInterrupted(f"interrupted: {saved} of {len(rows)} samples saved in "
                               f"{results_path}; run again with --resume to finish")
    final = read_results(results_path, spec, rows)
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
                         "spec.toml", MODEL_FILE]}
    replace_text(out_dir / "summary.json", dumps(summary, indent=2))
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
