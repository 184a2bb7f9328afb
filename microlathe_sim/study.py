"""Parameter sensitivity studies: ``microlathe study SPEC.toml``.

A TOML spec names a method (SALib's ``morris`` or ``sobol``; also ``oat``, one at a time, and a
full-factorial ``grid``), the run (trajectory, controller, duration, metrics) and the parameters
with their bounds, by the names of the registry (``microlathe_sim.parameters``). Every sample is
one closed-loop run; samples run on a local process pool (default) or a Dask cluster
(``--scheduler tcp://HOST:PORT``). Workers receive the model XML and the parameter values, never
compiled models. Each finished sample is appended at once to ``DIR/results.csv``; ``--resume``
finishes an interrupted study without repeating or losing samples.

Spec (the minimal form of the issue works as written)::

    method = "morris"        # morris | sobol | oat | grid
    samples = 4              # morris: trajectories r; sobol: base N (power of 2);
                             # oat: levels per parameter; grid: points per numeric parameter
    seed = 11
    trajectory = "step"      # linear | sine | step | circle
    controller = "rm"        # pi | rm | none
    duration_s = 0.3
    metrics = ["max_abs_error_um"]
    axis = "x"               # optional: the axis of the per-axis metrics (default x)
    num_levels = 4           # optional (morris)
    [parameters]
    "guide.friction" = [0.15, 0.35]          # numeric: [low, high]
    "rm.omega_n" = [200.0, 320.0]
    # grid only: a list of choices, e.g. "rm.discretization" = ["paper", "tustin"]
    [settings]               # optional: fixed values for every sample
    "encoder.noise_um" = 0.01
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.parameters import REGISTRY, split
from microlathe_sim.trajectories import TRAJECTORIES

METHODS = ("morris", "sobol", "oat", "grid")
AXIS_METRICS = (
    "max_abs_error_um", "rms_error_um", "final_error_um", "measured_max_abs_error_um",
    "measured_rms_error_um", "measured_final_error_um", "steady_state_error_um",
    "steady_state_max_abs_error_um", "oscillation_pp_um", "overshoot_um", "overshoot_pct",
    "tracking_max_abs_error_um",
)
RUN_METRICS = ("radial_error_max_um", "radial_error_rms_um", "measured_radial_error_max_um",
               "measured_radial_error_rms_um")
EXTRA_METRICS = ("rm_max_pole_magnitude",)
CRASH_ENV = "MICROLATHE_STUDY_CRASH_SAMPLE"
"""Fault injection for tests: a worker evaluating this sample index exits abruptly."""


@dataclass(frozen=True)
class StudySpec:
    method: str
    samples: int
    seed: int
    trajectory: str
    controller: str
    duration_s: float
    metrics: tuple[str, ...]
    parameters: dict  # name -> (low, high) or tuple of choices (grid)
    settings: dict = field(default_factory=dict)
    axis: str = "x"
    num_levels: int = 4
    text: str = ""
    path: str = ""

    @property
    def names(self) -> list[str]:
        return list(self.parameters)

    def problem(self) -> dict:
        return {"num_vars": len(self.parameters), "names": self.names,
                "bounds": [list(self.parameters[n]) for n in self.names]}

    def digest(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    def for_worker(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("text")
        return d


def _line_of(text: str, key: str) -> int | None:
    pat = re.compile(r'^\s*(?:"' + re.escape(key) + r'"|' + re.escape(key) + r")\s*=")
    for i, line in enumerate(text.splitlines(), 1):
        if pat.match(line):
            return i
    return None


def load_spec(path: str | Path) -> StudySpec:
    """Read and check a spec; every error names the file, the line and the key."""
    p = Path(path)
    if not p.is_file():
        raise MicrolatheError(f"study spec {p} does not exist")
    text = p.read_text()
    return parse_spec(text, str(p))


def parse_spec(text: str, where: str = "spec") -> StudySpec:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise MicrolatheError(f"{where}: malformed TOML: {err}") from None

    def fail(key: str, message: str):
        line = _line_of(text, key)
        at = f"{where}:{line}" if line else where
        raise MicrolatheError(f"{at}: {key}: {message}")

    known = {"method", "samples", "seed", "trajectory", "controller", "duration_s", "metrics",
             "parameters", "settings", "axis", "num_levels"}
    for key in raw:
        if key not in known:
            fail(key, f"unknown key (known: {', '.join(sorted(known))})")
    for key in ("method", "samples", "trajectory", "controller", "duration_s", "metrics",
                "parameters"):
        if key not in raw:
            raise MicrolatheError(f"{where}: missing key '{key}'")
    method = raw["method"]
    if method not in METHODS:
        fail("method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    samples = raw["samples"]
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        fail("samples", f"must be a positive integer, got {samples!r}")
    if method == "sobol" and samples & (samples - 1):
        fail("samples", f"Sobol base samples must be a power of 2, got {samples}")
    if method in ("oat", "grid") and samples < 2:
        fail("samples", f"{method} needs at least 2 levels, got {samples}")
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        fail("seed", f"must be a non-negative integer, got {seed!r}")
    if raw["trajectory"] not in TRAJECTORIES:
        fail("trajectory", f"must be one of {', '.join(TRAJECTORIES)}, "
                           f"got {raw['trajectory']!r}")
    if raw["controller"] not in ("pi", "rm", "none"):
        fail("controller", f"must be pi, rm or none, got {raw['controller']!r}")
    dur = raw["duration_s"]
    if isinstance(dur, bool) or not isinstance(dur, int | float) or not dur > 0 \
            or not math.isfinite(dur):
        fail("duration_s", f"must be a positive number, got {dur!r}")
    axis = raw.get("axis", "x")
    if axis not in ("x", "z"):
        fail("axis", f"must be x or z, got {axis!r}")
    levels = raw.get("num_levels", 4)
    if not isinstance(levels, int) or levels < 2 or levels % 2:
        fail("num_levels", f"must be an even integer >= 2, got {levels!r}")
    metrics = raw["metrics"]
    if not isinstance(metrics, list) or not metrics or \
            not all(isinstance(m, str) for m in metrics):
        fail("metrics", "must be a non-empty list of metric names")
    allowed = AXIS_METRICS + EXTRA_METRICS + (RUN_METRICS if raw["trajectory"] == "circle"
                                              else ())
    for m in metrics:
        if m not in allowed:
            fail("metrics", f"unknown metric '{m}' for the {raw['trajectory']} trajectory "
                            f"(known: {', '.join(allowed)})")
    if "rm_max_pole_magnitude" in metrics and raw["controller"] != "rm":
        fail("metrics", "rm_max_pole_magnitude needs controller = \"rm\"")
    params = raw["parameters"]
    if not isinstance(params, dict) or not params:
        fail("parameters", "must be a table with at least one parameter")
    parsed = {}
    for name, bounds in params.items():
        if name not in REGISTRY:
            fail(name, f"unknown parameter (known: {', '.join(sorted(REGISTRY))})")
        reg = REGISTRY[name]
        choices = (isinstance(bounds, list) and bounds and
                   all(isinstance(b, str | bool) for b in bounds))
        if choices:
            if method != "grid":
                fail(name, "a list of choices is only allowed with method = \"grid\"")
            for b in bounds:
                try:
                    reg.parse(b)
                except MicrolatheError as err:
                    fail(name, str(err))
            parsed[name] = tuple(bounds)
            continue
        if reg.kind not in ("float", "optional_float", "int"):
            fail(name, f"is a {reg.kind} setting: give a list of choices (grid) or put it "
                       "in [settings]")
        if not (isinstance(bounds, list) and len(bounds) == 2 and
                all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)):
            fail(name, f"bounds must be [low, high], got {bounds!r}")
        lo, hi = float(bounds[0]), float(bounds[1])
        if not lo < hi:
            fail(name, f"low bound {lo:g} must be below high bound {hi:g}")
        for b in (lo, hi):
            try:
                reg.check_bound(b, name)
            except MicrolatheError as err:
                fail(name, f"bound {b:g} is outside physical sense: {err}")
        parsed[name] = (lo, hi)
    settings = raw.get("settings", {})
    if not isinstance(settings, dict):
        fail("settings", "must be a table")
    fixed = {}
    for name, value in settings.items():
        if name not in REGISTRY:
            fail(name, f"unknown parameter (known: {', '.join(sorted(REGISTRY))})")
        if name in parsed:
            fail(name, "is both sampled and fixed")
        try:
            fixed[name] = REGISTRY[name].parse(value)
        except MicrolatheError as err:
            fail(name, str(err))
    return StudySpec(method=method, samples=samples, seed=seed, trajectory=raw["trajectory"],
                     controller=raw["controller"], duration_s=float(dur),
                     metrics=tuple(metrics), parameters=parsed, settings=fixed, axis=axis,
                     num_levels=levels, text=text, path=where)


# -- the sample matrix ---------------------------------------------------------------------------
def sample_matrix(spec: StudySpec) -> list[dict]:
    """Rows of parameter values, in the method's order (SALib analyses depend on it)."""
    names = spec.names
    if spec.method == "morris":
        from SALib.sample import morris

        x = morris.sample(spec.problem(), spec.samples, num_levels=spec.num_levels,
                          seed=spec.seed)
        return [dict(zip(names, map(float, row), strict=True)) for row in x]
    if spec.method == "sobol":
        from SALib.sample import sobol

        x = sobol.sample(spec.problem(), spec.samples, calc_second_order=True, seed=spec.seed)
        return [dict(zip(names, map(float, row), strict=True)) for row in x]
    axes = []
    for n in names:
        b = spec.parameters[n]
        if isinstance(b[0], str | bool):
            axes.append(list(b))
        else:
            values = np.linspace(b[0], b[1], spec.samples)
            if REGISTRY[n].kind == "int":
                values = np.unique(np.round(values))
            axes.append([float(v) for v in values])
    if spec.method == "grid":
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]
    # oat: the centre, then each parameter through its levels, the others at the centre
    centre = {n: (axes[i][len(axes[i]) // 2] if isinstance(axes[i][0], str | bool)
                  else 0.5 * (spec.parameters[n][0] + spec.parameters[n][1]))
              for i, n in enumerate(names)}
    rows = [dict(centre)]
    for i, n in enumerate(names):
        for v in axes[i]:
            row = dict(centre)
            row[n] = v
            rows.append(row)
    return rows


# -- one sample (runs in a worker) ---------------------------------------------------------------
_CACHE: dict = {}


def evaluate(xml: str, spec: dict, sample: int, values: dict) -> dict:
    """Run one sample; never raises: a failure is returned with its error."""
    t0 = time.perf_counter()
    if os.environ.get(CRASH_ENV) == str(sample):
        os._exit(3)
    out = {"sample": sample, **values}
    try:
        from microlathe_sim.experiment import run_trajectory
        from microlathe_sim.machine import Machine, MachineParams

        settings = {**spec["settings"], **values}
        parsed = {k: REGISTRY[k].parse(v) for k, v in settings.items()}
        parts = split(parsed)
        key = (hash(xml), tuple(sorted(parts.machine.items())))
        if key not in _CACHE:
            _CACHE.clear()
            _CACHE[key] = Machine.from_xml(xml, MachineParams(**parts.machine))
        machine = _CACHE[key]
        others = {k: v for k, v in parsed.items() if REGISTRY[k].target != "machine"}
        ex = run_trajectory(spec["trajectory"], spec["controller"], axis=spec["axis"],
                            duration_s=spec["duration_s"], settings=others, machine=machine,
                            config_overrides={"seed": spec["seed"] + sample})
        for m in spec["metrics"]:
            if m in RUN_METRICS:
                out[m] = float(ex.metrics[m])
            elif m == "rm_max_pole_magnitude":
                out[m] = _rm_pole(parts.rm)
            else:
                out[m] = float(ex.metrics["axes"][spec["axis"]][m])
        out["status"], out["error"] = "ok", ""
    except Exception as err:  # noqa: BLE001 - a failed sample is data, the study goes on
        for m in spec["metrics"]:
            out[m] = float("nan")
        msg = " ".join(str(err).split())
        out["status"], out["error"] = "failed", f"{type(err).__name__}: {msg}"[:300]
    out["wall_s"] = time.perf_counter() - t0
    return out


def _rm_pole(rm_kwargs: dict) -> float:
    from controllers import ReferenceModel, closed_loop

    rm = ReferenceModel(warn=False, **rm_kwargs)
    return float(closed_loop(rm, alpha1=rm.alpha1, alpha2=rm.alpha2).max_pole_magnitude)


# -- results file --------------------------------------------------------------------------------
def columns(spec: StudySpec) -> list[str]:
    return ["sample", *spec.names, *spec.metrics, "status", "error", "wall_s"]


def read_results(path: Path, spec: StudySpec) -> dict[int, dict]:
    """Completed rows of results.csv by sample; a torn last line (a kill mid-write) is cut."""
    if not path.exists():
        return {}
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
        path.write_bytes(data)
    rows = {}
    reader = csv.DictReader(io.StringIO(data.decode()))
    if reader.fieldnames and reader.fieldnames != columns(spec):
        raise MicrolatheError(f"{path}: its columns do not match the spec")
    for row in reader:
        if None in row or any(v is None for v in row.values()):
            continue
        try:
            rows[int(row["sample"])] = row
        except ValueError:
            continue
    return rows


class ResultsWriter:
    """Appends one row at a time and makes it durable at once (flush and fsync)."""

    def __init__(self, path: Path, spec: StudySpec) -> None:
        self.cols = columns(spec)
        new = not path.exists() or path.stat().st_size == 0
        self.f = path.open("a", newline="")
        self.w = csv.DictWriter(self.f, fieldnames=self.cols, extrasaction="ignore")
        if new:
            self.w.writeheader()
            self._sync()

    def write(self, row: dict) -> None:
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=self.cols, extrasaction="ignore").writerow(
            {k: _fmt(row.get(k, "")) for k in self.cols})
        self.f.write(buf.getvalue())  # one write per row
        self._sync()

    def _sync(self) -> None:
        self.f.flush()
        os.fsync(self.f.fileno())

    def close(self) -> None:
        self.f.close()


def _fmt(v):
    if isinstance(v, float):
        return repr(v)
    return v


# -- execution -----------------------------------------------------------------------------------
class _Local:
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


class _Dask:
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


def run_study(spec: StudySpec, out_dir: Path, *, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, progress: bool = True,
              machine_xml: str | None = None) -> dict:
    """Run (or resume) a study; write results.csv, indices.csv, the plot and summary.json."""
    from microlathe_sim.machine import Machine
    from microlathe_sim.parallel import Progress, default_workers

    out_dir.mkdir(parents=True, exist_ok=True)
    results_path = out_dir / "results.csv"
    spec_copy = out_dir / "spec.toml"
    if resume:
        if spec_copy.exists() and spec_copy.read_text() != spec.text:
            raise MicrolatheError(f"{spec.path} differs from the spec this study started with "
                                  f"({spec_copy}); resume with that spec or use another --out")
    elif results_path.exists() and results_path.stat().st_size > 0:
        raise MicrolatheError(f"{results_path} already holds results: run again with --resume "
                              "to finish that study, or choose another --out")
    spec_copy.write_text(spec.text)
    rows = sample_matrix(spec)
    done = read_results(results_path, spec) if resume else {}
    todo = [i for i in range(len(rows)) if i not in done]
    xml = machine_xml or Machine.load().xml
    wspec = spec.for_worker()
    jobs = [(xml, wspec, i, rows[i]) for i in todo]
    writer = ResultsWriter(results_path, spec)
    bar = Progress(len(jobs), prefix="study ", enabled=progress)
    t0 = time.perf_counter()
    executor = _Dask(scheduler) if scheduler else _Local(workers or default_workers())
    counts = {"ok": 0, "failed": 0}

    def on_result(row: dict) -> None:
        writer.write(row)
        counts[row["status"]] = counts.get(row["status"], 0) + 1
        bar.step(f"sample {row['sample']} {row['status']}")

    interrupted = False
    try:
        if jobs:
            executor.run(evaluate, jobs, on_result)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        executor.close(cancel=interrupted)
        writer.close()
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
               "ran_now": len(jobs), "resumed_from": len(done),
               "executor": f"dask {scheduler}" if scheduler else f"local x{executor.workers}",
               "wall_s": time.perf_counter() - t0, "indices": indices,
               "files": ["results.csv", "indices.csv", plot.name, *extra, "summary.json",
                         "spec.toml"]}
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


class StudyInterrupted(MicrolatheError):
    """Ctrl-C: what finished is saved; --resume finishes the rest."""


# -- analysis ------------------------------------------------------------------------------------
def _metric_matrix(spec: StudySpec, rows: list[dict], results: dict[int, dict]):
    y = np.full((len(rows), len(spec.metrics)), np.nan)
    for i, r in results.items():
        if i < len(rows) and r["status"] == "ok":
            y[i] = [float(r[m]) for m in spec.metrics]
    return y


def analyse(spec: StudySpec, rows: list[dict], results: dict[int, dict]) -> list[dict]:
    """Sensitivity indices per parameter and metric (failed samples handled as documented:
    Morris drops the trajectories they belong to; Sobol needs every sample)."""
    y = _metric_matrix(spec, rows, results)
    names = spec.names
    out = []
    if spec.method == "morris":
        from SALib.analyze import morris

        d = len(names)
        x = np.array([[r[n] for n in names] for r in rows])
        per = d + 1
        keep = [t for t in range(len(rows) // per)
                if np.all(np.isfinite(y[t * per:(t + 1) * per]))]
        idx = np.concatenate([np.arange(t * per, (t + 1) * per) for t in keep]) if keep \
            else np.array([], dtype=int)
        for j, m in enumerate(spec.metrics):
            if len(keep) < 2:
                out += [{"parameter": n, "metric": m, "mu_star": float("nan"),
                         "sigma": float("nan"), "mu": float("nan"),
                         "mu_star_conf": float("nan"), "note": "too few complete trajectories"}
                        for n in names]
                continue
            res = morris.analyze(spec.problem(), x[idx], y[idx, j], num_levels=spec.num_levels,
                                 seed=spec.seed)
            for k, n in enumerate(names):
                out.append({"parameter": n, "metric": m, "mu_star": float(res["mu_star"][k]),
                            "sigma": float(res["sigma"][k]), "mu": float(res["mu"][k]),
                            "mu_star_conf": float(res["mu_star_conf"][k]),
                            "trajectories": len(keep)})
    elif spec.method == "sobol":
        from SALib.analyze import sobol

        for j, m in enumerate(spec.metrics):
            if not np.all(np.isfinite(y[:, j])):
                out += [{"parameter": n, "metric": m, "S1": float("nan"), "S1_conf": float("nan"),
                         "ST": float("nan"), "ST_conf": float("nan"),
                         "note": "failed samples: Sobol indices need every sample"} for n in names]
                continue
            res = sobol.analyze(spec.problem(), y[:, j], calc_second_order=True, seed=spec.seed)
            for k, n in enumerate(names):
                out.append({"parameter": n, "metric": m, "S1": float(res["S1"][k]),
                            "S1_conf": float(res["S1_conf"][k]), "ST": float(res["ST"][k]),
                            "ST_conf": float(res["ST_conf"][k])})
    else:
        for j, m in enumerate(spec.metrics):
            for n in names:
                if spec.method == "oat":
                    sel = [i for i, r in enumerate(rows) if i > 0 and all(
                        r[o] == rows[0][o] for o in names if o != n)]
                else:
                    sel = list(range(len(rows)))
                groups: dict = {}
                for i in sel:
                    if np.isfinite(y[i, j]):
                        groups.setdefault(rows[i][n], []).append(y[i, j])
                means = {k: float(np.mean(v)) for k, v in groups.items()}
                rng = max(means.values()) - min(means.values()) if means else float("nan")
                row = {"parameter": n, "metric": m, "main_effect_range": rng,
                       "levels": json.dumps({str(k): v for k, v in means.items()})}
                numeric = [k for k in means if isinstance(k, int | float)
                           and not isinstance(k, bool)]
                if len(numeric) >= 2:
                    row["slope_per_unit"] = float(np.polyfit(numeric,
                                                             [means[k] for k in numeric], 1)[0])
                out.append(row)
    return out


def index_columns(spec: StudySpec) -> list[str]:
    if spec.method == "morris":
        return ["parameter", "metric", "mu_star", "sigma", "mu", "mu_star_conf"]
    if spec.method == "sobol":
        return ["parameter", "metric", "S1", "S1_conf", "ST", "ST_conf"]
    return ["parameter", "metric", "main_effect_range", "slope_per_unit", "levels"]


def write_indices(path: Path, indices: list[dict], spec: StudySpec) -> None:
    cols = index_columns(spec)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for row in indices:
            w.writerow({k: _fmt(row.get(k, "")) for k in cols})


def format_table(indices: list[dict], spec: StudySpec) -> str:
    cols = [c for c in index_columns(spec) if c != "levels"]
    lines = ["  ".join(f"{c:>18}" for c in cols)]
    for row in indices:
        cells = []
        for c in cols:
            v = row.get(c, "")
            cells.append(f"{v:>18.4g}" if isinstance(v, float) else f"{v!s:>18}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def plot_indices(path: Path, indices: list[dict], spec: StudySpec) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = list(spec.metrics)
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 4.2), squeeze=False)
    for j, m in enumerate(metrics):
        ax = axes[0, j]
        rows = [r for r in indices if r["metric"] == m]
        names = [r["parameter"] for r in rows]
        if spec.method == "morris":
            xs = [r["mu_star"] for r in rows]
            ys = [r["sigma"] for r in rows]
            ax.scatter(xs, ys, color="#1f77b4")
            for n, xv, yv in zip(names, xs, ys, strict=True):
                ax.annotate(n, (xv, yv), fontsize=8, xytext=(4, 4), textcoords="offset points")
            ax.set_xlabel("mu* (mean |elementary effect|)")
            ax.set_ylabel("sigma (interaction / nonlinearity)")
            finite = [v for v in xs + ys if np.isfinite(v)]
            top = max(finite) if finite else 1.0
            ax.plot([0, top], [0, top], ":", color="0.6", lw=0.8)
        elif spec.method == "sobol":
            k = np.arange(len(rows))
            ax.bar(k - 0.2, [r["S1"] for r in rows], 0.4, yerr=[r["S1_conf"] for r in rows],
                   label="S1", capsize=3)
            ax.bar(k + 0.2, [r["ST"] for r in rows], 0.4, yerr=[r["ST_conf"] for r in rows],
                   label="ST", capsize=3)
            ax.set_xticks(k, names, rotation=20, fontsize=8)
            ax.set_ylabel("Sobol index")
            ax.legend(fontsize=8)
        else:
            ax.bar(names, [r["main_effect_range"] for r in rows], color="#2ca02c")
            ax.set_ylabel("range of the main effect")
            ax.tick_params(axis="x", rotation=20, labelsize=8)
        ax.set_title(m, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{spec.method} study: {spec.trajectory}, {spec.controller} "
                 f"({Path(spec.path).name})", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_grid(path: Path, spec: StudySpec, rows: list[dict], results: dict[int, dict]) -> Path:
    """Two-parameter grid: each metric against the first numeric parameter, a line per level
    of the other."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a, b = spec.names
    if isinstance(spec.parameters[a][0], str | bool):
        a, b = b, a
    y = _metric_matrix(spec, rows, results)
    fig, axes = plt.subplots(1, len(spec.metrics), figsize=(5.2 * len(spec.metrics), 4.0),
                             squeeze=False)
    levels = sorted({r[b] for r in rows}, key=str)
    for j, m in enumerate(spec.metrics):
        ax = axes[0, j]
        for lev in levels:
            idx = [i for i, r in enumerate(rows) if r[b] == lev]
            idx.sort(key=lambda i: rows[i][a])
            ax.plot([rows[i][a] for i in idx], y[idx, j], "o-", ms=4, label=f"{b} = {lev}")
        if m == "rm_max_pole_magnitude":
            ax.axhline(1.0, color="0.4", ls=":", lw=0.8)
        ax.set_xlabel(a)
        ax.set_title(m, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"grid study: {spec.trajectory}, {spec.controller} ({Path(spec.path).name})",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
