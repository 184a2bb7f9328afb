"""Planning: a parsed program timed along its path and sampled at the servo period.

Feeds clamped to the machine, each move's speed and acceleration limited by each slide's
(:class:`MachineLimits`' ``axis_feed_um_s``, ``axis_accel_um_s2``: a move along a slide at that
slide's, a diagonal at what both allow, G0 at the fastest they allow), a trapezoidal speed
profile, exact stop at corners and speed through tangent junctions; the reference as a
0.1 um pulse train.
May import only what a program is (``microlathe_sim.nc.program``, ``path``, ``language``'s error)
and numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from microlathe_sim.nc.language import ProgramError
from microlathe_sim.nc.path import Segment
from microlathe_sim.nc.program import DEFAULT_LIMITS, MachineLimits, Program

ACCEL_LIMIT_UM_S2 = None
"""``plan``'s default acceleration: None, each slide's own (``MachineLimits.axis_accel_um_s2``);
a number [um/s^2] applies to the path on every slide."""
TANGENT_TOL_RAD = 1e-3
"""Junctions turning less than this run through at speed; the others stop exactly."""


@dataclass
class Motion:
    """The servo reference of a program, sampled at the servo period.

    Attributes:
        time_s: (n,). x_um, z_um: exact path points (n,). x_ref_um, z_ref_um: the pulse train
        (whole pulses of 0.1 um). pulses_x, pulses_z: pulses per period (n,). spindle_rpm: (n,)
        signed. line: program line of the segment under way at each sample (n,).
        duration_s: end of motion. sync_starts_s: when each run of spindle-synchronised moves
        (G33, G76) starts, at the spindle's index (a whole number of revolutions of the
        programmed speed since it was switched on), so every pass of a thread starts at the
        same spindle angle. per_rev: (n,) True where the move under way is fed per revolution
        (G95) or synchronised (G33, G76): :class:`SpindleFollower` times those by the measured
        spindle.
    """

    time_s: np.ndarray
    x_um: np.ndarray
    z_um: np.ndarray
    x_ref_um: np.ndarray
    z_ref_um: np.ndarray
    pulses_x: np.ndarray
    pulses_z: np.ndarray
    spindle_rpm: np.ndarray
    line: np.ndarray
    duration_s: float
    sync_starts_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    per_rev: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    files: tuple[str | None, ...] = (None,)  # the files of ``file_index``; None: the program
    file_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int16))

    def where(self, k: int, program_path: str) -> str:
        """The file of the line under way at sample ``k`` (a subroutine file's own)."""
        i = int(self.file_index[k]) if k < self.file_index.size else 0
        return self.files[i] or program_path


def _profile(length, v0, vc, v1, a):
    """Trapezoidal profile over ``length``: returns (times, function t -> s)."""
    if length <= 0:
        return 0.0, lambda t: np.zeros_like(t)
    vc = max(vc, 1e-12)
    d1 = (vc * vc - v0 * v0) / (2 * a)
    d3 = (vc * vc - v1 * v1) / (2 * a)
    if d1 + d3 > length:  # triangle: peak below the feed
        vc = math.sqrt(max((2 * a * length + v0 * v0 + v1 * v1) / 2, 0.0))
        d1 = (vc * vc - v0 * v0) / (2 * a)
        d3 = (vc * vc - v1 * v1) / (2 * a)
    d2 = max(length - d1 - d3, 0.0)
    t1 = (vc - v0) / a
    t2 = d2 / vc
    t3 = (vc - v1) / a
    total = t1 + t2 + t3

    def s_of(t):
        t = np.clip(t, 0, total)
        return np.where(t < t1, v0 * t + 0.5 * a * t * t,
               np.where(t < t1 + t2, d1 + vc * (t - t1),
                        d1 + d2 + vc * (t - t1 - t2) - 0.5 * a * (t - t1 - t2) ** 2))
    return total, s_of


MAX_DURATION_S = 600.0
"""Default bound on a program's simulated duration (``--max-duration``)."""


def plan(program: Program, period_s: float = 0.005, *,
         accel_um_s2: float | None = ACCEL_LIMIT_UM_S2,
         tail_s: float = 0.0, max_duration_s: float = MAX_DURATION_S,
         limits: MachineLimits | None = None) -> Motion:
    """Time the program's path and sample it at the servo period.

    A program longer than ``max_duration_s`` is refused before anything is sampled, naming its
    longest move (a dwell or a very slow feed). ``limits``: the machine's
    (:class:`MachineLimits`; its pulse is the reference's resolution), None for the defaults
    (the experiments layer builds it from the machine). ``accel_um_s2``: one acceleration
    for the path on every slide instead of each slide's own."""
    lim = DEFAULT_LIMITS if limits is None else limits
    pulse = lim.pulse_um
    segs = program.segments
    speed, accel = _caps(segs, lim, accel_um_s2)
    vj = _junction_speeds(segs, speed, accel)
    pieces, seg_t0, sync_starts, duration = _timeline(program, vj, speed, accel)
    if duration + tail_s > max_duration_s:
        longest = max(pieces, key=lambda p: p[1])
        raise ProgramError(
            f"{longest[2].where or program.path}:{longest[2].line}:{longest[2].col or 1}: "
            "the program runs "
            f"{duration:.4g} s (this move "
            f"{longest[1]:.4g} s), more than --max-duration {max_duration_s:g} s; raise "
            "--max-duration to run it")
    total = duration + tail_s
    ticks = np.arange(int(math.floor(total / period_s + 1e-9)) + 1) * period_s
    pts, lines, per_rev, files, file_index = _sample(pieces, ticks)
    ref = pulse * np.round(pts / pulse)
    pulses = np.diff(np.round(pts / pulse), axis=0, prepend=0.0).astype(np.int64)
    rpm = _spindle_rpm(program, ticks, pts, seg_t0 + [duration], duration)
    return Motion(time_s=ticks, x_um=pts[:, 0], z_um=pts[:, 1], x_ref_um=ref[:, 0],
                  z_ref_um=ref[:, 1], pulses_x=pulses[:, 0], pulses_z=pulses[:, 1],
                  spindle_rpm=rpm, line=lines, duration_s=duration,
                  sync_starts_s=np.array(sync_starts), per_rev=per_rev,
                  files=files, file_index=file_index)


def _reach(seg: Segment):
    """The largest share of the move on each slide (|dx/ds|, |dz/ds|) along ``seg``: its
    direction for a line, the worst of its tangents for an arc (0 for a dwell)."""
    if seg.kind == "line" and seg.length > 0:
        n = seg.length
        return (abs(seg.end[0] - seg.start[0]) / n, abs(seg.end[1] - seg.start[1]) / n)
    if seg.kind == "arc" and seg.length > 0:
        th = seg.theta0 + seg.sweep * np.linspace(0.0, 1.0, 65)
        share = np.abs(np.stack([np.cos(th), np.sin(th)], axis=1))  # (x, z) of the tangent
        for q in range(-8, 9):  # an axis's extreme tangent inside the sweep
            t = q * math.pi / 2
            if min(seg.theta0, seg.theta0 + seg.sweep) <= t <= max(seg.theta0,
                                                                   seg.theta0 + seg.sweep):
                share = np.vstack([share, np.abs([math.cos(t), math.sin(t)])])
        return share.max(axis=0)
    return np.zeros(2)


def _caps(segs: list[Segment], limits: MachineLimits,
          accel_um_s2: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Each move's cruise speed and acceleration along its path [um/s, um/s^2]: the feed (G0:
    none) capped so that no slide exceeds its speed, the acceleration so that none exceeds
    its own. Synchronised moves keep their feed (the interpreter refuses a thread faster than
    the machine)."""
    vmax = np.asarray(limits.axis_feed_um_s, dtype=float)
    amax = (np.full(2, float(accel_um_s2)) if accel_um_s2 is not None
            else np.asarray(limits.axis_accel_um_s2, dtype=float))
    speed, accel = np.zeros(len(segs)), np.zeros(len(segs))
    vx, vz, ax, az = (float(v) for v in (*vmax, *amax))
    for i, s in enumerate(segs):
        share_x, share_z = (float(v) for v in _reach(s))  # plain floats: a line's caps cost
        v_cap = min(vx / share_x if share_x > 1e-12 else math.inf,  # no numpy call
                    vz / share_z if share_z > 1e-12 else math.inf)
        a_cap = min(ax / share_x if share_x > 1e-12 else math.inf,
                    az / share_z if share_z > 1e-12 else math.inf)
        if not math.isfinite(a_cap):  # a dwell or an empty move
            v_cap, a_cap = float(vmax.max()), float(amax.max())
        if s.sync_um_rev > 0:
            speed[i] = s.feed_um_s
        elif s.rapid:
            speed[i] = v_cap
        else:
            speed[i] = min(s.feed_um_s, v_cap)
        accel[i] = a_cap
    return speed, accel


def _junction_speeds(segs: list[Segment], speed: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """The speed at each junction: the lower cruise speed through a tangent one, 0 at corners
    and where a synchronised run starts, then limited by what each move's acceleration
    reaches both ways."""
    n = len(segs)
    vj = np.zeros(n + 1)
    for i in range(n - 1):
        a, b = segs[i], segs[i + 1]
        ta, tb = a.tangent(True), b.tangent(False)
        if ta is not None and tb is not None and \
                math.acos(float(np.clip(ta @ tb, -1, 1))) < TANGENT_TOL_RAD:
            vj[i + 1] = min(speed[i], speed[i + 1])
    for i, s in enumerate(segs):  # a synchronised run starts from rest, at the index
        if s.sync_um_rev > 0 and (i == 0 or segs[i - 1].sync_um_rev == 0):
            vj[i] = 0.0
    lengths = [s.length for s in segs]
    for i in range(n):  # forward: reachable from the previous junction
        vj[i + 1] = min(vj[i + 1], math.sqrt(vj[i] ** 2 + 2 * accel[i] * lengths[i]))
    for i in range(n - 1, -1, -1):  # backward: able to stop / slow for the next
        vj[i] = min(vj[i], math.sqrt(vj[i + 1] ** 2 + 2 * accel[i] * lengths[i]))
    return vj


def _timeline(program: Program, vj: np.ndarray, speed: np.ndarray, accel: np.ndarray) -> tuple:
    """The pieces (t_start, duration, segment, s_of) of the program's motion, when each
    segment is reached, when each synchronised run starts (at the spindle's index, waiting
    for it), and the duration."""
    segs = program.segments
    pieces = []
    t = 0.0
    rpm_at = {ev.at_segment: ev.rpm for ev in program.spindle}  # the last at each segment
    rate, revs, sync_starts = 0.0, 0.0, []  # spindle rev/s; its angle in turns (0 at t = 0)
    seg_t0 = []  # when each segment is reached (its spindle events take effect)
    for i, s in enumerate(segs):
        seg_t0.append(t)
        if i in rpm_at:
            rate = abs(rpm_at[i]) / 60.0
        if s.sync_um_rev > 0 and (i == 0 or segs[i - 1].sync_um_rev == 0):
            frac = revs - math.floor(revs)
            if rate > 0 and 1e-9 < frac < 1 - 1e-9:  # wait for the index
                wait = (1.0 - frac) / rate
                hold = Segment("dwell", s.start.copy(), s.start.copy(), 0.0, s.line,
                               dwell_s=wait)
                pieces.append((t, wait, hold, _still))
                t += wait
                revs = math.ceil(revs - 1e-9)
            sync_starts.append(t)
        if s.kind == "dwell":
            pieces.append((t, s.dwell_s, s, _still))
            t += s.dwell_s
            revs += s.dwell_s * rate
            continue
        dur, s_of = _profile(s.length, vj[i], speed[i], vj[i + 1], accel[i])
        pieces.append((t, dur, s, s_of))
        t += dur
        revs += dur * rate
    return pieces, seg_t0, sync_starts, t


def _still(tt):
    return np.zeros_like(tt)


def _sample(pieces: list, ticks: np.ndarray) -> tuple:
    """The path's points, lines, per-revolution flags, files and each tick's file at
    ``ticks``."""
    pts = np.zeros((ticks.size, 2))
    lines = np.zeros(ticks.size, dtype=int)
    per_rev = np.zeros(ticks.size, dtype=bool)
    files: list[str | None] = [None]
    file_index = np.zeros(ticks.size, dtype=np.int16)
    if not pieces:
        return pts, lines, per_rev, tuple(files), file_index
    # each tick in the first piece not yet over at it (the last holds the tail)
    ends = np.array([p[0] + p[1] for p in pieces])
    which = np.minimum(np.searchsorted(ends, ticks, side="right"), len(pieces) - 1)
    bounds = np.flatnonzero(np.diff(which, prepend=-1, append=len(pieces) + 1))
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        t0, dur, seg, s_of = pieces[which[lo]]
        lines[lo:hi] = seg.line
        per_rev[lo:hi] = seg.per_rev
        if seg.where is not None:
            if seg.where not in files:
                files.append(seg.where)
            file_index[lo:hi] = files.index(seg.where)
        if seg.kind == "dwell":
            pts[lo:hi] = seg.start
            continue
        local = np.clip(ticks[lo:hi] - t0, 0.0, dur)
        pts[lo:hi] = seg.point(s_of(local))
    return pts, lines, per_rev, tuple(files), file_index


def _spindle_rpm(program: Program, ticks: np.ndarray, pts: np.ndarray, seg_start: list,
                 duration: float) -> np.ndarray:
    """The programmed spindle speed at each tick (G96: following the radius)."""
    rpm = np.zeros(ticks.size)
    for ev in program.spindle:
        t_on = seg_start[ev.at_segment] if ev.at_segment < len(seg_start) else duration
        on = ticks >= t_on - 1e-12
        if ev.css_um_s > 0:  # G96: the speed follows the radius (slide x from the axis's)
            r = np.abs(pts[on, 0] - ev.axis_x_um)
            with np.errstate(divide="ignore"):
                free = np.where(r > 0, ev.css_um_s / (2 * math.pi * np.maximum(r, 1e-300))
                                * 60.0, np.inf)
            rpm[on] = math.copysign(1.0, ev.rpm or 1.0) * np.minimum(free, ev.max_rpm)
        else:
            rpm[on] = ev.rpm
    return rpm


def contour_error_um(program: Program, x_um: np.ndarray, z_um: np.ndarray) -> np.ndarray:
    """Distance of each point from the programmed path (all motion segments)."""
    pts = np.c_[x_um, z_um]
    segs = [s for s in program.segments if s.kind != "dwell"]
    if not segs:
        return np.linalg.norm(pts, axis=1)
    return np.min(np.vstack([s.distance(pts) for s in segs]), axis=0)


class SpindleFollower:
    """Moves fed per revolution (G95) and spindle-synchronised ones (G33, G76) timed by the
    spindle as it turns, not as it was programmed: the servo calls it at each sample with the
    measured spindle speed and angle, and gets the reference there (whole 0.1 um pulses) and
    the spindle voltage.

    The program's clock tau runs at the sample period, and during per-revolution moves at the
    measured over the programmed speed. At the start of each run of synchronised moves (the
    planned index, ``Motion.sync_starts_s``) it stops until the measured angle passes a whole
    turn, then goes on by the time since: every pass starts at the spindle's index. The
    reference is the planned path at tau (linear between its 5 ms samples); so is the
    spindle's voltage (its S words and G96's speed follow the program's progress)."""

    def __init__(self, motion: Motion, period_s: float, volts: np.ndarray | None = None, *,
                 limits: MachineLimits | None = None):
        self.motion, self.period_s, self.volts = motion, period_s, volts
        self.pulse_um = (DEFAULT_LIMITS if limits is None else limits).pulse_um
        self.omega_plan = np.abs(motion.spindle_rpm) * 2 * math.pi / 60.0
        self.gates = np.sort(np.asarray(motion.sync_starts_s, dtype=float))
        self.tau = 0.0
        self._gate: float | None = None  # the index being waited for: (tau held there)
        self._target_turn = 0

    def __call__(self, k: int, speed_rad_s: float, angle_rad: float) -> dict[str, float]:
        m, dt = self.motion, self.period_s
        turns = abs(angle_rad) / (2 * math.pi)
        omega = abs(speed_rad_s)
        if k > 0 and self._gate is None:
            i = min(int(self.tau / dt + 1e-9), m.time_s.size - 1)
            rate = omega / self.omega_plan[i] if m.per_rev[i] and self.omega_plan[i] > 0 else 1.0
            new = self.tau + dt * rate
            ahead = self.gates[(self.gates > self.tau + 1e-12) & (self.gates <= new + 1e-12)]
            if ahead.size:  # an index to wait for: hold there from now
                self._gate = float(ahead[0])
                self._target_turn = math.ceil(turns - 1e-9)
                new = self._gate
            self.tau = new
        if self._gate is not None:
            if turns >= self._target_turn and omega > 0 and k > 0:
                self.tau = self._gate + (turns - self._target_turn) * 2 * math.pi / omega
                self._gate = None
            else:
                self.tau = self._gate
        tau = min(self.tau, float(m.time_s[-1]))
        pulse = self.pulse_um
        out = {a: pulse * round(float(np.interp(tau, m.time_s, v)) / pulse)
               for a, v in (("x", m.x_um), ("z", m.z_um))}
        if self.volts is not None:
            out["spindle_v"] = float(self.volts[min(int(tau / dt + 1e-9), self.volts.size - 1)])
        return out
