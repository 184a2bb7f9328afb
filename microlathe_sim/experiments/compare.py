"""Every controller on the paper's four tests, the periodic ones over many periods.

:func:`compare` runs each controller with its defaults (PI's symmetric optimum of the paper's
model, RM at the paper's wn = 320, the learning, adaptive and observer forms around them) on
linear, step, sine and circle, the sine and the circle for ``periods`` periods (so that learning
is measured after it has happened), in parallel worker processes, a few runs to a worker call
stepped together on one ``mujoco.batch.Batch``. Learning controllers need a periodic
reference: they run the sine and the circle only.
Each controller's worst case over the plant's ranges: :mod:`microlathe_sim.study.robustness`.
The hysteresis-compensated controllers' drive curves are identified once, before the runs.
"""

from __future__ import annotations

from microlathe_sim import controller_spec
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.experiments.closed_loop import CONTROLLERS, identify_drives, run_trajectories
from microlathe_sim.experiments.parallel import Progress, TaskPool, default_workers
from microlathe_sim.experiments.trajectories import TRAJECTORIES

TESTS = ("linear", "step", "sine", "circle")
DEFAULT_CONTROLLERS = tuple(c for c in CONTROLLERS if c != "none")

FIGURES = {  # (test, metric key, where) shown in COMPARE.md, in this order
    "linear max after 0.1 s [um]": ("linear", "tracking_max_abs_error_um", "x"),
    "linear RMS [um]": ("linear", "rms_error_um", "x"),
    "step steady-state [um]": ("step", "steady_state_error_um", "x"),
    "step oscillation p-p [um]": ("step", "oscillation_pp_um", "x"),
    "sine last-period RMS [um]": ("sine", "last_period_rms_error_um", "x"),
    "sine last-period max [um]": ("sine", "last_period_max_abs_error_um", "x"),
    "circle last-period max radial [um]": ("circle", "last_period_radial_error_max_um", None),
    "circle RMS radial [um]": ("circle", "radial_error_rms_um", None),
}


def _tasks(many: list[tuple]) -> list:
    """Runs ``(xml, trajectory, controller, duration_s, run_fields, drives, keep)`` stepped
    together (``run_trajectories``), each on its own machine; a run that failed raises its
    error, as it would alone. Returns each run's metrics, controller reprs and, with ``keep``,
    its result (without the poses unless ``keep`` is ``"poses"``)."""
    import dataclasses

    from microlathe_sim.machine import Machine

    jobs = [{"trajectory": t, "controller": c, "duration_s": d, "config_overrides": f,
             "machine": Machine.from_xml(xml), "drives": drives}
            for xml, t, c, d, f, drives, _ in many]
    return [(ex.metrics, ex.controller_repr,
             (ex.result if keep == "poses" else
              dataclasses.replace(ex.result, qpos=ex.result.qpos[:, :0])) if keep else None)
            for ex, (*_, keep) in zip(run_trajectories(jobs, raise_errors=True), many,
                                      strict=True)]


def applies(controller, trajectory: str) -> bool:
    """Learning needs a periodic reference; cross-coupling a two-axis path (the circle)."""
    spec = controller_spec.parse(controller)
    traj = TRAJECTORIES[trajectory]
    return ((not spec.learns or traj.period_s is not None)
            and (not spec.two_axis or traj.two_axis))


def check_controllers(controllers) -> None:
    """Refuse a controller :func:`compare` does not run (the built-ins, by their defaults)."""
    for c in controllers:
        if c not in CONTROLLERS:
            raise MicrolatheError(f"--controllers: unknown controller '{c}' (choose from "
                                  f"{', '.join(DEFAULT_CONTROLLERS)})")


def simulated_seconds(controllers, periods: int) -> float:
    """Simulated seconds of all the runs of :func:`compare` (for the up-front bound): per
    controller the four tests it applies to, the periodic ones over ``periods`` periods."""
    total = 0.0
    for c in controllers:
        for t in TESTS:
            if applies(c, t):
                traj = TRAJECTORIES[t]
                total += traj.period_s * periods if traj.period_s else traj.default_duration_s
    return total


def _drives(machine, controllers, run_fields) -> dict:
    """The drive models of the hysteresis-compensated and feedforward controllers among
    ``controllers``, identified once on ``machine`` with the runs' settings (they do not
    depend on the base)."""
    from microlathe_sim.settings import Settings

    specs = [controller_spec.parse(c) for c in controllers]
    wanted = [s for s in specs if s.needs_drive_curve]
    if not wanted:
        return {}
    settings = Settings().with_run(**(run_fields or {}))
    models = identify_drives(wanted[0], machine, settings.run_config(machine, 1.0), ("x", "z"))
    return {s.name: models for s in wanted}


def compare(machine, controllers=DEFAULT_CONTROLLERS, *, periods: int = 10,
            workers: int | None = None, progress: bool = True,
            run_fields: dict | None = None, keep_results: bool | str = False) -> dict:
    """Run ``controllers`` on the four tests; return ``{"runs": {test: {controller: metrics}},
    "figures": {controller: {figure: value or None}}, ...}``; with ``keep_results`` also
    ``"results": {(test, controller): RunResult}`` (the poses left out, unless
    ``keep_results="poses"``: a recording draws the lathe)."""
    check_controllers(controllers)
    if not 1 <= periods <= 100:
        raise MicrolatheError(f"--periods must be between 1 and 100, got {periods}")
    durations = {t: (TRAJECTORIES[t].period_s * periods if TRAJECTORIES[t].period_s
                     else TRAJECTORIES[t].default_duration_s) for t in TESTS}
    drives = _drives(machine, controllers, run_fields)
    tasks = [(f"{t} {c}", (machine.xml, t, c, durations[t], dict(run_fields or {}),
                           drives.get(c, {}), keep_results))
             for c in controllers for t in TESTS if applies(c, t)]
    bar = Progress(len(tasks), prefix="compare ", enabled=progress)
    with TaskPool(workers or default_workers()) as pool:
        done = pool.run_batched(_tasks, tasks, bar)
    runs: dict = {t: {} for t in TESTS}
    reprs: dict = {}
    results: dict = {}
    for key, (metrics, rep, result) in done.items():
        t, c = key.split(" ", 1)
        runs[t][c] = metrics
        reprs[c] = rep.get("x", "")
        if result is not None:
            results[(t, c)] = result
    figures = {}
    for c in controllers:
        row = {}
        for name, (t, key, axis) in FIGURES.items():
            m = runs[t].get(c)
            if m is None:
                row[name] = None
            else:
                row[name] = float(m["axes"][axis][key] if axis else m[key])
        figures[c] = row
    out = {"controllers": list(controllers), "periods": periods, "durations_s": durations,
           "runs": runs, "figures": figures, "controller_repr": reprs}
    if keep_results:
        out["results"] = results
    return out

