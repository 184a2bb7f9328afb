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
``d = u * command_gain_um`` micrometres (the PZT's nominal extension), saturated at the full
move (:func:`full_move_m`; from the full-step swing ``pzt_stroke``, the model's
``pzt_stroke_m``, calibrated so that the full command feeds the paper's 0.4 mm/s at 200 Hz).
The gain is the model's ``drive_command_gain_um`` (x) and ``drive_command_gain_z_um`` (z),
micrometres per unit of ``u``, calibrated so that identification on the machine gives the
paper's alpha2; see model/README.md. Under ``threshold``, moves with ``|d|`` below
``fine_threshold_um`` are made by the feed PZT alone, clamp engaged (fine mode), as long as
the PZT stays inside its range; otherwise the drive steps, which also re-centres the PZT.
Friction gives fine positioning a dead band: the PZT must first change its force by up to
twice the main slide's friction (on a reversal) before the slide moves, i.e. up to
``2 F_friction / k`` of extension.

Two step sequences (``drive.sequence``):

* ``smooth`` (the default): the feed PZT makes every move it has the range for, clamp engaged
  (fine mode, any size up to the full move); when the PZT would leave its range the drive
  steps, and the step's swing is what a fine move of d extends the PZT by (its gain on a long
  rise, every play operator of the hysteresis moving) plus the mechanism's spring-back
  (:func:`step_loss_m`), starting near the end of the PZT's range so that the fine moves
  after it have room. The move per cycle is then the commanded one, step or fine, and the
  command-to-move curve is monotone from 0 to the full move (:func:`full_move_m`: the d
  whose step swings by ``pzt_stroke``, the same top speed).
* ``threshold`` (the earlier drive): fine mode below ``fine_threshold_um``, else a step of swing
  d centred on the PZT's zero. A step loses the spring-back, so commands of 0.45-0.7 um a cycle
  make no move at all (docs/machine.md, "The drive's curve").

The PZT amplifier is slew-rate limited (current-limited): the feed actuator's activation is its
extension and the control its rate, so each phase is a linear ramp computed here once per phase;
MuJoCo integrates it natively, with no Python inside the physics steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from microlathe_sim.machine.friction import presliding_elements, virgin_displacement_m
from microlathe_sim.machine.hysteresis import NoHysteresis, PrandtlIshlinskii
from microlathe_sim.machine.model import Design

IDLE, FINE, STEP = 0, 1, 2
PHASES = 4
SEQUENCES = ("smooth", "threshold")
RANGE_MARGIN = 0.8
"""A ``smooth`` step starts at this fraction of the PZT's half range on the side it pushes
from, so that the push ends low in the range and the fine moves after it have room."""


def step_loss_m(design: Design) -> float:
    """The move a step cycle loses to the mechanism's compliance [m], from the design alone.

    Between the push (clamp engaged, the main slide sliding at its friction F) and the next
    release (clamp open, the clamping stage retracting against its released friction F_r), the
    feed PZT's force on the main slide swings by F + F_r; three compliances take that swing
    out of the PZT's extension:

    * the main contact's spring-back when the push ends: on Masing's rule (the Maxwell-slip
      contacts obey it) twice its virgin displacement at (F + F_r)/2;
    * the engaged clamp contact's pre-sliding under the push, its virgin displacement at F + F_r
      (it engages fresh each cycle);
    * the feed PZT's own compression, (F + F_r)/k.

    Rigid contacts (no pre-sliding) leave the PZT's term alone.
    """
    f_main, f_rel = design.main_friction_n, design.clamp_released_friction_n
    swing = f_main + f_rel
    loss = swing / design.pzt_stiffness_n_per_m
    delta = design.guide_presliding_m
    if delta > 0:
        law = design.guide_presliding_law
        main = presliding_elements(law, f_main, delta)
        loss += 2 * virgin_displacement_m(main, f_main, swing / 2)
        f_clamp = design.clamp_engaged_friction_n
        loss += virgin_displacement_m(presliding_elements(law, f_clamp, delta), f_clamp, swing)
    return float(loss)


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
        fine_threshold_um: under ``threshold``, moves below this are made in fine mode [um].
        hysteresis: model the feed PZT's hysteresis (ratio from the design).
        sequence: ``smooth`` or ``threshold`` (:data:`SEQUENCES`).
    """

    def __init__(self, design: Design, *, phase_s: float, command_gain_um: float,
                 fine_threshold_um: float, hysteresis: bool = True,
                 sequence: str = "smooth") -> None:
        if sequence not in SEQUENCES:
            raise ValueError(f"drive sequence must be one of {', '.join(SEQUENCES)}, "
                             f"got {sequence!r}")
        self.design = design
        self.phase_s = phase_s
        self.sequence = sequence
        self.gain_m = command_gain_um * 1e-6
        self.fine_threshold_m = fine_threshold_um * 1e-6
        self.stroke_m = design.pzt_stroke_m
        self.half_range_m = design.pzt_range_m / 2
        ratio = design.pzt_hysteresis_ratio if hysteresis else 0.0
        if ratio > 0:
            self.hysteresis = PrandtlIshlinskii.for_loop(self.stroke_m / 2, ratio)
        else:
            self.hysteresis = NoHysteresis()
        self.loss_m = step_loss_m(design) if sequence == "smooth" else 0.0
        self.rise_gain = rise_gain(design, hysteresis)
        self.full_move_m = full_move_m(design, sequence, hysteresis)
        self._swing_table = _swing_table(self.hysteresis)
        self.reset()

    def reset(self) -> None:
        self.v = 0.0  # nominal drive input (voltage, in metres of nominal extension)
        self.e = 0.0  # extension target reached at the end of the last plan [m]
        self.hysteresis.reset(0.0)

    def move_for(self, command: float) -> float:
        """The commanded move d of a cycle for command ``u`` [m], saturated at the full move."""
        # plain float min/max (np.clip on a scalar costs microseconds, run twice a cycle)
        full = self.full_move_m
        return float(min(max(command * self.gain_m, -full), full))

    def _extension(self, v: float) -> float:
        half = self.half_range_m
        return float(min(max(self.hysteresis.update(v), -half), half))

    def _voltage_swing(self, swing_m: float) -> float:
        """The input swing whose rise, after a fall of at least twice the largest play, extends
        the PZT by ``swing_m``: each play operator of radius r rises by max(0, w - 2r)."""
        if self._swing_table is None:
            return swing_m
        for c, nxt, rise_c, slope in self._swing_table:
            if slope > 0 and rise_c + slope * (nxt - c) >= swing_m:
                return float(c + (swing_m - rise_c) / slope)
        raise ValueError("swing beyond the hysteresis model")  # pragma: no cover

    def _input_for(self, extension_m: float) -> float:
        """The input that moves the PZT from its state to ``extension_m`` in one monotone
        move: exact, since the extension is piecewise linear in the move's end point, with
        corners where a play operator starts to move (z_i -+ r_i) and slope sum(w) beyond."""
        h = self.hysteresis
        if isinstance(h, NoHysteresis):
            return extension_m
        ends = np.sort(np.concatenate([h.z - h.r, h.z + h.r]))
        ext = (h.w * np.maximum(ends[:, None] - h.r,
                                np.minimum(ends[:, None] + h.r, h.z))).sum(axis=1)
        if extension_m <= ext[0]:
            return float(ends[0] + (extension_m - ext[0]) / h.w.sum())
        if extension_m >= ext[-1]:
            return float(ends[-1] + (extension_m - ext[-1]) / h.w.sum())
        k = int(np.searchsorted(ext, extension_m))
        span = ext[k] - ext[k - 1]
        frac = (extension_m - ext[k - 1]) / span if span > 0 else 0.0
        return float(ends[k - 1] + frac * (ends[k] - ends[k - 1]))

    def plan(self, command: float) -> PhasePlan:
        """Plan the next cycle for the servo command ``u`` (dimensionless, eq. 10 input)."""
        if not np.isfinite(command):
            raise ValueError(f"drive command must be finite, got {command!r}")
        d = self.move_for(command)
        t = self.phase_s
        if abs(d) < 1e-12:
            return PhasePlan((0.0, 0.0, 0.0, 0.0), (True,) * 4, IDLE, 0.0)
        if self.sequence == "smooth":  # the extension itself must stay in range
            fine_ok = abs(self.hysteresis.peek(self.v + d)) <= self.half_range_m
        else:
            fine_ok = abs(self.v + d) <= self.half_range_m
        if fine_ok and (self.sequence == "smooth" or abs(d) < self.fine_threshold_m):
            self.v += d
            e_new = self._extension(self.v)
            rate = (e_new - self.e) / t
            self.e = e_new
            return PhasePlan((0.0, 0.0, rate, 0.0), (True,) * 4, FINE, d)
        if self.sequence == "smooth":
            w = self._voltage_swing(self.rise_gain * abs(d) + self.loss_m)
            v_start = self._input_for(-np.sign(d) * RANGE_MARGIN * self.half_range_m)
            v_end = v_start + np.sign(d) * w
        else:
            v_start, v_end = -d / 2, d / 2
        e_start = self._extension(v_start)
        e_end = self._extension(v_end)
        rates = ((e_start - self.e) / t, 0.0, (e_end - e_start) / t, 0.0)
        self.v, self.e = v_end, e_end
        return PhasePlan(rates, (False, True, True, True), STEP, d)


def _swing_table(h) -> tuple[tuple[float, float, float, float], ...] | None:
    """The pieces of a long rise's extension as a function of the input swing w (the rise is
    piecewise linear in w, corners at 2 r_i): (corner, next corner, rise at the corner, slope
    beyond it) each; None without hysteresis. The play radii and weights never change, so
    :meth:`StepFeedDrive._voltage_swing` reads this instead of recomputing it every cycle."""
    if isinstance(h, NoHysteresis):
        return None
    corners = np.sort(2 * h.r)
    table = []
    for j, c in enumerate(corners):
        nxt = corners[j + 1] if j + 1 < len(corners) else np.inf
        active = h.w[2 * h.r <= c + 1e-18]
        rise_c = float(np.sum(h.w * np.maximum(0.0, c - 2 * h.r)))
        table.append((c, nxt, rise_c, float(active.sum())))
    return tuple(table)


def rise_gain(design: Design, hysteresis: bool = True) -> float:
    """What a fine move of d extends the feed PZT by, per unit d, on a long rise (every play
    operator of its hysteresis moving): the sum of the PI model's weights, 1 without it."""
    ratio = design.pzt_hysteresis_ratio if hysteresis else 0.0
    if ratio <= 0:
        return 1.0
    return float(PrandtlIshlinskii.for_loop(design.pzt_stroke_m / 2, ratio).w.sum())


def full_move_m(design: Design, sequence: str = "smooth", hysteresis: bool = True) -> float:
    """The largest commanded move d of a cycle [m]. ``threshold``: the full-step swing
    ``pzt_stroke``. ``smooth``: the d whose step swing (the PZT's rise gain times d plus the
    spring-back) is the full-step swing, so both sequences share the full step's top speed."""
    if sequence == "smooth":
        return float((design.pzt_stroke_m - step_loss_m(design))
                     / rise_gain(design, hysteresis))
    return float(design.pzt_stroke_m)
