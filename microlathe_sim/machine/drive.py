"""The step-feed drive of one slide: from the servo's command ``u`` to the PZTs' phase plan.

One cycle lasts 1/200 s and has four phases of equal length (1.25 ms each):

======  ==========================  =========================  =========================
phase   step mode                   fine mode                  idle
======  ==========================  =========================  =========================
0       clamp released; feed PZT    clamp engaged, hold        clamp engaged, hold
        ramps to the start -d/2
        (the clamping stage moves,
        the main slide is held by
        its guide friction)
1       clamp engaged, settle       clamp engaged, hold        clamp engaged, hold
2       clamp engaged; feed PZT     clamp engaged; feed PZT    clamp engaged, hold
        ramps to +d/2: pushes the   ramps by d: pushes the
        main slide by about d       main slide by about d
3       dwell                       dwell                      dwell
======  ==========================  =========================  =========================

Command mapping (the servo's ``u`` is the paper's eq. 10 input): the commanded move of a cycle is
``d = u * command_gain_um`` micrometres, saturated at the full-step swing ``pzt_stroke`` (the
model's ``pzt_stroke_m``, calibrated so that the full step feeds the paper's 0.4 mm/s at 200 Hz).
The gain is the model's ``drive_command_gain_um`` (micrometres per unit of ``u``), calibrated so
that identification on the machine gives the paper's alpha2; see model/README.md.
Moves with ``|d|`` below ``fine_threshold_um`` are made by the feed PZT alone, clamp engaged
(fine mode), as long as the PZT stays inside its range; otherwise the drive steps, which also
re-centres the PZT. Friction gives fine positioning a dead band: the PZT must first change its
force by up to twice the main slide's friction (on a reversal) before the slide moves, i.e. up to
``2 F_friction / k`` of extension.

The PZT amplifier is slew-rate limited (current-limited): the feed actuator's activation is its
extension and the control its rate, so each phase is a linear ramp computed here once per phase;
MuJoCo integrates it natively, with no Python inside the physics steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from microlathe_sim.machine.hysteresis import NoHysteresis, PrandtlIshlinskii
from microlathe_sim.machine.model import Design

IDLE, FINE, STEP = 0, 1, 2
PHASES = 4


@dataclass(frozen=True)
class PhasePlan:
    """What one axis's PZTs do during one cycle.

    Attributes:
        rates_m_s: feed-PZT extension rate of each phase [m/s], shape (4,).
        clamp: clamp engaged in each phase, shape (4,).
        mode: IDLE, FINE or STEP.
        move_m: the commanded move d of the cycle [m].
    """

    rates_m_s: tuple[float, float, float, float]
    clamp: tuple[bool, bool, bool, bool]
    mode: int
    move_m: float


IDLE_PLAN = PhasePlan((0.0, 0.0, 0.0, 0.0), (True, True, True, True), IDLE, 0.0)
"""Clamps engaged, no PZT motion: the plan before the first command."""


class StepFeedDrive:
    """Turns one servo command into the four-phase plan of one axis.

    Args:
        design: the machine's resolved design values.
        phase_s: duration of one phase [s] (a quarter of the cycle).
        command_gain_um: commanded move per unit of ``u`` [um].
        fine_threshold_um: moves below this are made in fine mode [um].
        hysteresis: model the feed PZT's hysteresis (ratio from the design).
    """

    def __init__(self, design: Design, *, phase_s: float, command_gain_um: float,
                 fine_threshold_um: float, hysteresis: bool = True) -> None:
        self.design = design
        self.phase_s = phase_s
        self.gain_m = command_gain_um * 1e-6
        self.fine_threshold_m = fine_threshold_um * 1e-6
        self.stroke_m = design.pzt_stroke_m
        self.half_range_m = design.pzt_range_m / 2
        ratio = design.pzt_hysteresis_ratio if hysteresis else 0.0
        if ratio > 0:
            self.hysteresis = PrandtlIshlinskii.for_loop(self.stroke_m / 2, ratio)
        else:
            self.hysteresis = NoHysteresis()
        self.reset()

    def reset(self) -> None:
        self.v = 0.0  # nominal drive input (voltage, in metres of nominal extension)
        self.e = 0.0  # extension target reached at the end of the last plan [m]
        self.hysteresis.reset(0.0)

    def move_for(self, command: float) -> float:
        """The commanded move d of a cycle for command ``u`` [m], saturated at the stroke."""
        return float(np.clip(command * self.gain_m, -self.stroke_m, self.stroke_m))

    def _extension(self, v: float) -> float:
        return float(np.clip(self.hysteresis.update(v), -self.half_range_m, self.half_range_m))

    def plan(self, command: float) -> PhasePlan:
        """Plan the next cycle for the servo command ``u`` (dimensionless, eq. 10 input)."""
        if not np.isfinite(command):
            raise ValueError(f"drive command must be finite, got {command!r}")
        d = self.move_for(command)
        t = self.phase_s
        if abs(d) < 1e-12:
            return PhasePlan((0.0, 0.0, 0.0, 0.0), (True,) * 4, IDLE, 0.0)
        if abs(d) < self.fine_threshold_m and abs(self.v + d) <= self.half_range_m:
            self.v += d
            e_new = self._extension(self.v)
            rate = (e_new - self.e) / t
            self.e = e_new
            return PhasePlan((0.0, 0.0, rate, 0.0), (True,) * 4, FINE, d)
        v_start, v_end = -d / 2, d / 2
        e_start = self._extension(v_start)
        e_end = self._extension(v_end)
        rates = ((e_start - self.e) / t, 0.0, (e_end - e_start) / t, 0.0)
        self.v, self.e = v_end, e_end
        return PhasePlan(rates, (False, True, True, True), STEP, d)
