"""Identify the drive's per-cycle move curve on the machine, for hysteresis compensation.

The experiment (what an engineer would do on the real machine at commissioning): hold a steady
command ``u`` on one axis, open loop, and read the mean move per cycle off the encoder (a
straight-line fit of the encoder reading over the run after a settling time); repeat for a
ladder of commands from fine moves to the full step. The feed PZT's hysteresis shows in the
step cycles as a loading curve (each step sweeps the PZT from -d/2 to +d/2, a symmetric loop
whose excursion is twice the PI model's loading curve at d/2), together with the spring-back
the slide loses when the clamp lets go (a dead zone). The fine moves' mean gain includes the
contacts' compliance and the PZT's re-centring steps.

:func:`identify_drive` fits a :class:`controllers.hysteresis.StepFeedModel` to the points: the
fine moves' gain by least squares through the origin, the steps' curve as a PI loading curve
(NNLS weights over evenly spaced thresholds). ``pi_hc`` and ``rm_hc`` wrap PI and RM in its
per-cycle inverse.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers import OpenLoop
from controllers.hysteresis import StepFeedModel, fit_play_model
from microlathe_sim.servo import RunConfig, ServoLoop

LADDER_UM = (0.1, 0.2, 0.3, 0.38, 0.45, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2, 1.5, 1.8, 2.1)
"""Commanded moves d [um] of the ladder; the full step is added from the machine."""
RUN_S = 0.25
SETTLE_S = 0.05
STEP_THRESHOLDS = 12

def measure_moves(machine, axis: str, config: RunConfig, ladder_um=LADDER_UM,
                  run_s: float = RUN_S,
                  settle_s: float = SETTLE_S) -> tuple[np.ndarray, np.ndarray]:
    """The ladder's commanded moves d and the mean move per cycle each made [um], read off the
    encoder. ``config`` is the run's (servo period, latency, encoder noise); its duration is
    replaced by ``run_s``."""
    cfg = dataclasses.replace(config.resolve(machine), duration_s=run_s, trace_window_s=None)
    gain = cfg.command_gain_um
    full = machine.design.pzt_stroke_m * 1e6
    d = np.array(sorted({*ladder_um, full}))
    d = d[d <= full]
    moves = []
    for di in d:
        r = ServoLoop(machine, cfg).run({axis: OpenLoop(command=di / gain)},
                                        references={axis: lambda t: 0.0 * t})
        t = r.time_s
        late = t >= settle_s
        slope = np.polyfit(t[late], r.axes[axis].measured_um[late], 1)[0]
        moves.append(slope * config.servo_period_s)
    return d, np.array(moves)


def fit_drive(d_um, moves_um, *, command_gain_um: float, fine_threshold_um: float,
              full_step_um: float) -> StepFeedModel:
    """A :class:`StepFeedModel` from the ladder's points."""
    d = np.asarray(d_um, dtype=float)
    m = np.maximum(np.asarray(moves_um, dtype=float), 0.0)  # a move backwards is noise
    fine = d < fine_threshold_um
    if fine.sum() < 1 or (~fine).sum() < 2:
        raise ValueError("the ladder needs fine moves and at least two steps")
    fine_gain = float(d[fine] @ m[fine] / (d[fine] @ d[fine]))
    thresholds = np.linspace(0.0, full_step_um, STEP_THRESHOLDS, endpoint=False)
    step = fit_play_model(d[~fine], m[~fine], thresholds)
    return StepFeedModel(command_gain_um=command_gain_um, fine_threshold_um=fine_threshold_um,
                         fine_gain=fine_gain, fine_max_move_um=float(m[fine].max()),
                         step=step, full_step_um=full_step_um)


def identify_drive(machine, axis: str, config: RunConfig) -> StepFeedModel:
    """Run the ladder on ``axis`` and fit its model. It costs a ladder of open-loop runs:
    identify once per machine and settings (``experiments.closed_loop.identify_drives``) and
    hand the model to every run that needs it."""
    cfg = config.resolve(machine)
    d, moves = measure_moves(machine, axis, cfg)
    model = fit_drive(d, moves, command_gain_um=cfg.command_gain_um,
                      fine_threshold_um=cfg.fine_threshold_um,
                      full_step_um=machine.design.pzt_stroke_m * 1e6)
    model.ladder = {"d_um": d.tolist(), "move_um": moves.tolist()}
    return model
