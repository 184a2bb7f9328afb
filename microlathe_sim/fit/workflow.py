"""One fit from files to figures: read the logs, report their excitation, fit what they
identify (:func:`~microlathe_sim.fit.estimate.staged_fit`), validate (the ``--validate``
logs, or leave-one-log-out), and gather the summary that ``fit.json`` holds."""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.fit import estimate
from microlathe_sim.fit.excitation import COUPLINGS, excitation_report
from microlathe_sim.fit.replay import Replay, nominal_values, read_log

MISFIT = 1.5
"""A residual sigma above this many encoder floors is flagged: a local minimum or a model that
cannot reproduce the logs (the intervals then understate the error)."""

LOLO_EVALUATIONS = 4
"""Residual evaluations of each leave-one-log-out refit (from the all-logs values)."""


def load_replays(paths: Sequence[str], option: str) -> tuple[list[Replay], list[dict]]:
    """The logs at ``paths`` as replays, with their provenance (path, SHA-256)."""
    replays, prov = [], []
    for p in paths:
        if not Path(p).is_file():
            raise MicrolatheError(f"{option} {p}: no such log file")
        replays.append(Replay.of(read_log(p), Path(p).name))
        prov.append({"path": str(p), "sha256": hashlib.sha256(Path(p).read_bytes()).hexdigest()})
    return replays, prov


def encoder_floor_um(replays: Sequence[Replay], logs_meta: Sequence[Mapping]) -> float:
    """The least noise of an encoder increment: two quantisations (q^2 / 12 each) and twice
    the logged noise variance."""
    q = max(float(m.get("encoder_resolution_um", 0.0625)) for m in logs_meta)
    noise = max(float(m.get("encoder_noise_um", 0.0)) for m in logs_meta)
    return math.sqrt(2 * q * q / 12 + 2 * noise * noise)


def fit_logs(paths: Sequence[str], params: Mapping[str, float | None], *, pool,
             validate: Sequence[str] = (), model: str | None = None,
             max_evaluations: int = 40, seed: int = 0,
             progress: Callable[[str], None] | None = None,
             settings: Mapping[str, object] | None = None) -> tuple[dict, dict]:
    """(summary, data): the fit of ``params`` (name -> start or None: the model's value) to
    the logs at ``paths``; data holds the arrays for the figure. ``settings``: registry values
    every rollout runs with (not fitted), e.g. ``{"sim.preset": "coarse"}``."""
    t0 = time.perf_counter()
    replays, prov = load_replays(paths, "LOG")
    val_replays, val_prov = load_replays(validate, "--validate")
    metas = [read_log(p).meta for p in paths]
    nominal = nominal_values(model)
    start = {n: (nominal[n] if v is None else float(v)) for n, v in params.items()}
    nominal_ex = {**nominal, **start}
    excitation = excitation_report(replays, list(params), nominal_ex)
    names = excitation["identified"]
    if progress:
        progress(f"excitation: {excitation['total']}; identified {', '.join(names) or 'none'}")
    fixed = {**dict(settings or {}), **{n: v for n, v in start.items() if n not in names}}
    problem = estimate.Problem(replays, fixed, pool, model)
    floor = encoder_floor_um(replays, metas)
    result = estimate.staged_fit(problem, names, {n: start[n] for n in names}, excitation,
                                 max_evaluations=max_evaluations, floor_um=floor, seed=seed,
                                 progress=progress)
    before = {n: start[n] for n in names}
    after = {n: result.values[n] for n in names}
    if val_replays:
        method, rows = "--validate", estimate.validation_rows(problem, val_replays, before, after)
    elif len(replays) > 1:
        method, rows = "leave-one-log-out", _leave_one_out(problem, names, before, after)
    else:
        method, rows = "none (one log, no --validate)", []
    summary = _summary(result, start, excitation, floor, method, rows)
    summary["provenance"] = _provenance(prov, val_prov, model, seed)
    summary["settings"] = dict(settings or {})  # held fixed in every rollout
    summary["runs"] = problem.runs
    summary["wall_s"] = time.perf_counter() - t0
    data = _figure_data(problem, replays, before, after)
    return summary, data


def _leave_one_out(problem, names, before, after) -> list[dict]:
    rows = []
    for i, held in enumerate(problem.replays):
        rest = [r for j, r in enumerate(problem.replays) if j != i]
        sub = estimate.Problem(rest, problem.fixed, problem.pool, problem.model)
        values = dict(after)
        if names:
            res, _, _ = estimate.least_squares_stage(sub, "leave-one-out", names, after,
                                                     LOLO_EVALUATIONS)
            values.update(res.values)
        problem.runs += sub.runs
        rows += estimate.validation_rows(problem, [held], before, values)
    return rows


def _summary(result, start, excitation, floor, method, rows) -> dict:
    unc = result.uncertainty
    params = {}
    for n in result.names:
        params[n] = {"start": start[n], "value": result.values[n],
                     "interval_95": list(unc.intervals[n]), "sd_jtj": unc.sd_jtj[n],
                     "sd_bootstrap": unc.sd_bootstrap[n]}
    couplings = []
    for a, b, why in COUPLINGS:
        if a in result.names and b in result.names:
            i, j = result.names.index(a), result.names.index(b)
            couplings.append({"a": a, "b": b, "why": why, "correlation": unc.correlation[i][j]})
        elif a in start or b in start:
            couplings.append({"a": a, "b": b, "why": why, "correlation": None})
    return {
        "converged": result.converged, "params": params,
        "misfit": bool(unc is not None and unc.sigma_um > MISFIT * floor),
        "not_identified": {n: {"reason": w, "kept": start[n]}
                           for n, w in excitation["not_identified"].items()},
        "correlation": {"names": result.names, "matrix": unc.correlation if unc else []},
        "couplings": couplings, "excitation": excitation,
        "stages": [{"name": s.name, "params": s.params, "values": s.values,
                    "cost_before": s.cost_before, "cost_after": s.cost_after,
                    "status": s.status, "evaluations": s.evaluations, "message": s.message}
                   for s in result.stages],
        "latency_split": result.latency_split,
        "noise": {"residual_sigma_um": unc.sigma_um if unc else None,
                  "encoder_floor_um": floor, "bootstrap_block": unc.block if unc else None,
                  "bootstrap_replicates": estimate.BOOTSTRAP_REPLICATES,
                  "residual": "increments of position (simulated minus logged) [um]"},
        "validation": {"method": method, "rows": rows},
    }


def _provenance(prov, val_prov, model, seed) -> dict:
    import platform
    from importlib import metadata

    import mujoco
    import scipy

    try:
        version = metadata.version("microlathe_sim")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a bare checkout
        version = "unknown"

    return {"logs": prov, "validate": val_prov, "model": model or "model/microlathe.xml",
            "bootstrap_seed": seed,
            "versions": {"microlathe_sim": version, "mujoco": mujoco.__version__,
                         "numpy": np.__version__, "scipy": scipy.__version__,
                         "python": platform.python_version()}}


def _figure_data(problem, replays, before, after) -> dict:
    sims = problem.simulate([before, after])
    return {"replays": replays, "before": sims[0], "after": sims[1]}
