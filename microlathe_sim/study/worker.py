"""One sample of a study, run in a worker process: settings parsed once, one closed-loop run.
"""

from __future__ import annotations

import os
import time

from microlathe_sim.experiments.closed_loop import run_trajectory
from microlathe_sim.machine import Machine
from microlathe_sim.settings import Settings
from microlathe_sim.study.spec import CRASH_ENV, RUN_METRICS

_CACHE: dict = {}


def evaluate(xml: str, spec: dict, sample: int, values: dict) -> dict:
    """Run one sample; never raises: a failure is returned with its error."""
    t0 = time.perf_counter()
    if os.environ.get(CRASH_ENV) == str(sample):
        os._exit(3)
    out = {"sample": sample, **values}
    try:
        settings = Settings.from_values({**spec["settings"], **values},
                                        seed=spec["seed"] + sample)
        key = (hash(xml), settings.machine)
        if key not in _CACHE:
            _CACHE.clear()
            _CACHE[key] = Machine.from_xml(xml, settings.machine)
        ex = run_trajectory(spec["trajectory"], spec["controller"], axis=spec["axis"],
                            duration_s=spec["duration_s"], settings=settings,
                            machine=_CACHE[key])
        for m in spec["metrics"]:
            if m in RUN_METRICS:
                out[m] = float(ex.metrics[m])
            elif m == "rm_max_pole_magnitude":
                out[m] = _rm_pole(settings.controller_kwargs("rm"))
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
