"""The open-loop experiments of the drive: a step feed of one axis, and holding after a feed.

:func:`feed` runs the clamp/push cycle at a fixed command and measures travel, velocity and
step size; :func:`hold` pushes both axes for some cycles, lets them ring down and measures the
drift of the true position with the drive idle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers import OpenLoop, Playback
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.machine import AXES
from microlathe_sim.machine.drive import FINE, STEP
from microlathe_sim.servo import RunConfig, ServoLoop, full_stroke_command
from microlathe_sim.servo.result import RunResult


def feed(machine, config: RunConfig, axis: str, *, stroke: float = 1.0,
         reverse: bool = False) -> tuple[dict, RunResult]:
    """``stroke`` (0 < stroke <= 1) of the full step on ``axis``, every cycle, open loop, for
    ``config.duration_s``: the figures (``travel_um``, ``velocity_mm_s``, ``step_um_mean`` of
    the stepping cycles, ``move_um_mean`` of all, ``cycles`` that stepped, ``fine_cycles``
    that moved the PZT alone, ...) and the run."""
    if not 0 < stroke <= 1.0:
        raise MicrolatheError(f"--stroke must be at most 1 (full stroke), got {stroke:g}")
    u = (-1.0 if reverse else 1.0) * stroke * full_stroke_command(machine, config, axis)
    result = ServoLoop(machine, config).run({axis: OpenLoop(command=u)})
    tr = result.axes[axis]
    travel = float(tr.true_um[-1] - tr.true_um[0])
    moves = np.diff(tr.true_um)[1:]
    steps = moves[tr.mode[:-1][1:] == STEP]
    return {
        "axis": axis,
        "command": u,
        "commanded_move_um": float(tr.move_um[0]),
        "travel_um": travel,
        "velocity_mm_s": travel * 1e-3 / result.sim_s,
        "step_um_mean": float(np.mean(steps)) if steps.size else 0.0,
        "step_um_std": float(np.std(steps)) if steps.size else 0.0,
        "move_um_mean": float(np.mean(moves)) if moves.size else 0.0,
        "cycles": int(np.count_nonzero(tr.mode[:-1] == STEP)),
        "fine_cycles": int(np.count_nonzero(tr.mode[:-1] == FINE)),
        "sim_s": result.sim_s,
        "wall_s": result.wall_s,
        "rtf": result.rtf,
        "timestep_s": result.timestep_s,
        "phase_strides": list(result.phase_strides),
    }, result


@dataclass(frozen=True)
class HoldPlan:
    """The timeline of :func:`hold`, in servo periods: ``pushed`` periods of pushing (the
    feed's cycles and the one in which the last command's cycle ends), then the settling up to
    ``lead``, then the hold; ``total_s`` the whole run."""

    feed_first: int
    pushed: int
    lead: int
    period_s: float
    total_s: float

    @classmethod
    def make(cls, duration_s: float, feed_first: int, settle_s: float,
             period_s: float | None = None) -> HoldPlan:
        if feed_first < 0:
            raise MicrolatheError(f"--feed-first must be >= 0, got {feed_first}")
        if not (math.isfinite(settle_s) and 0 <= settle_s <= 1.0):
            raise MicrolatheError(f"--settle must be between 0 and 1 s, got {settle_s:g}")
        period = period_s or RunConfig().servo_period_s
        # one extra period: the last command's cycle ends a latency after its sample
        pushed = feed_first + 1 if feed_first else 0
        lead = pushed + (int(math.ceil(settle_s / period - 1e-9)) if feed_first else 0)
        return cls(feed_first, pushed, lead, period, duration_s + lead * period)


def hold(machine, config: RunConfig, axis: str, plan: HoldPlan) -> tuple[dict, RunResult]:
    """Push both axes ``plan.feed_first`` full cycles, settle, then hold with the drive idle:
    the drift, the largest excursion and the settling of each axis [nm], and the run."""
    result = ServoLoop(machine, config).run(
        {a: Playback(commands=[full_stroke_command(machine, config, a)] * plan.feed_first)
         for a in AXES})
    start = plan.lead  # first sample of the hold: the drive is idle from here on
    out = {"axis": axis, "feed_first_cycles": plan.feed_first,
           "settle_s": (plan.lead - plan.pushed) * plan.period_s}
    for a in AXES:
        tr = result.axes[a]
        out[f"settle_nm_{a}"] = float(tr.true_um[start] - tr.true_um[plan.pushed]) * 1e3
        x = tr.true_um[start:]
        out[f"drift_nm_{a}"] = float(x[-1] - x[0]) * 1e3
        out[f"max_excursion_nm_{a}"] = float(np.max(np.abs(x - x[0]))) * 1e3
        out[f"position_um_{a}"] = float(x[0])
    out["drift_nm"] = out[f"drift_nm_{axis}"]
    out["hold_s"] = float(result.time_s[-1] - result.time_s[start])
    out.update(sim_s=result.sim_s, wall_s=result.wall_s, rtf=result.rtf,
               timestep_s=result.timestep_s, phase_strides=list(result.phase_strides))
    return out, result
