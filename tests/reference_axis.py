"""An independent reference for one axis of the step-feed drive: rigid Coulomb friction,
integrated by scipy phase by phase with stick/slip events.

It shares no code with the simulator: only the design values (masses, PZT stiffness and
damping, friction forces, stroke, cycle), which the caller passes in. Two bodies on one line,
the main slide (held by its guide friction) and the clamping stage (held by the clamp's
friction, switched per phase), joined by the feed PZT, a spring-damper whose free length is
the commanded extension e(t):

    F = k (e(t) - (x_main - x_stage)) - c (v_main - v_stage)   (on the main slide; -F on the stage)

Each body either sticks (v = 0 while |applied force| <= its friction limit) or slides
(m a = applied - F_c sign(v)). The cycle, without hysteresis, for a move d: phase 0 clamp
released, e ramps to -d/2; phase 1 clamp engaged, hold; phase 2 clamp engaged, e ramps to
+d/2 (the push); phase 3 dwell. Each ramp is linear over its phase (a slew-limited amplifier).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp


@dataclass(frozen=True)
class Axis:
    """Design values of one axis [SI]."""

    m_main: float
    m_stage: float
    k: float
    c: float
    friction_main: float
    friction_on: float
    friction_off: float
    phase_s: float


class _State:
    def __init__(self):
        self.x = np.zeros(2)  # main, stage [m]
        self.v = np.zeros(2)
        self.stuck = [True, True]
        self.direction = [0.0, 0.0]  # sign of the velocity of a sliding body


def _pzt_force(ax: Axis, e, x, v):
    return ax.k * (e - (x[0] - x[1])) - ax.c * (v[0] - v[1])


def _phase(ax: Axis, st: _State, e0: float, e1: float, clamp_engaged: bool) -> None:
    """Integrate one phase: e ramps linearly from e0 to e1 over ``ax.phase_s``."""
    T = ax.phase_s
    rate = (e1 - e0) / T
    limits = np.array([ax.friction_main, ax.friction_on if clamp_engaged else ax.friction_off])
    masses = np.array([ax.m_main, ax.m_stage])
    t = 0.0

    def applied(tt, x, v):
        f = _pzt_force(ax, e0 + rate * tt, x, v)
        return np.array([f, -f])

    def settle_modes(tt):
        """At an instant of possible change: decide stick or slip for each body at rest."""
        for _ in range(3):  # a body's change can change the other's applied force
            changed = False
            f = applied(tt, st.x, st.v)
            for i in range(2):
                if limits[i] <= 0.0:  # no friction: the body is always free
                    st.stuck[i], st.direction[i] = False, 0.0
                    continue
                if st.stuck[i] and abs(f[i]) > limits[i] * (1 + 1e-12):
                    st.stuck[i], st.direction[i] = False, float(np.sign(f[i]))
                    changed = True
                elif not st.stuck[i] and st.v[i] == 0.0:
                    if abs(f[i]) <= limits[i]:
                        st.stuck[i], st.direction[i] = True, 0.0
                    else:
                        st.direction[i] = float(np.sign(f[i]))
            if not changed:
                break

    settle_modes(0.0)
    stalls = 0
    while t < T * (1 - 1e-12):
        stalls += 1
        if stalls > 10_000:
            raise RuntimeError("stick/slip events do not advance the time")
        stuck = list(st.stuck)
        direction = list(st.direction)

        def rhs(tt, y, stuck=stuck, direction=direction):
            x, v = y[:2], y[2:]
            f = applied(tt, x, v)
            a = np.zeros(2)
            for i in range(2):
                if not stuck[i]:
                    a[i] = (f[i] - limits[i] * direction[i]) / masses[i]
            vv = np.where(stuck, 0.0, v)
            return np.concatenate([vv, a])

        events = []
        for i in range(2):
            if limits[i] <= 0.0:
                def ev(tt, y):
                    return 1.0
            elif stuck[i]:
                def ev(tt, y, i=i):
                    f = applied(tt, y[:2], y[2:])
                    return limits[i] - abs(f[i])
            else:
                def ev(tt, y, i=i, direction=direction):
                    return direction[i] * y[2 + i]
            ev.terminal, ev.direction = True, -1
            events.append(ev)
        y0 = np.concatenate([st.x, np.where(stuck, 0.0, st.v)])
        sol = solve_ivp(rhs, (t, T), y0, method="DOP853", events=events, rtol=1e-11,
                        atol=[1e-15, 1e-15, 1e-11, 1e-11], max_step=T / 50)
        if not sol.success:
            raise RuntimeError(sol.message)
        st.x, st.v = sol.y[:2, -1].copy(), sol.y[2:, -1].copy()
        t = float(sol.t[-1])
        f = applied(t, st.x, st.v)
        for i in range(2):
            if stuck[i]:
                st.v[i] = 0.0
                if len(sol.t_events[i]):  # the applied force reached the friction limit
                    st.stuck[i], st.direction[i] = False, float(np.sign(f[i]))
            elif len(sol.t_events[i]):  # a sliding body came to rest: stick or reverse
                st.v[i] = 0.0
                if abs(f[i]) <= limits[i]:
                    st.stuck[i], st.direction[i] = True, 0.0
                else:
                    st.direction[i] = float(np.sign(f[i]))


def mean_step_um(ax: Axis, move_m: float, cycles: int = 20, skip: int = 4,
                 settle_fraction: float = 0.0) -> float:
    """Mean advance of the main slide per cycle over cycles ``skip``..``cycles`` [um].

    ``settle_fraction``: phase 0's ramp ends this part of the phase early; the PZT then holds
    with the clamp still released.
    """
    st = _State()
    e = 0.0
    pos = [0.0]
    ramp = dataclasses.replace(ax, phase_s=ax.phase_s * (1 - settle_fraction))
    hold = dataclasses.replace(ax, phase_s=ax.phase_s * settle_fraction)
    for _ in range(cycles):
        _phase(ramp, st, e, -move_m / 2, clamp_engaged=False)
        if settle_fraction > 0:
            _phase(hold, st, -move_m / 2, -move_m / 2, clamp_engaged=False)
        _phase(ax, st, -move_m / 2, -move_m / 2, clamp_engaged=True)
        _phase(ax, st, -move_m / 2, move_m / 2, clamp_engaged=True)
        _phase(ax, st, move_m / 2, move_m / 2, clamp_engaged=True)
        e = move_m / 2
        pos.append(st.x[0])
    pos = np.array(pos)
    return float((pos[cycles] - pos[skip]) / (cycles - skip) * 1e6)
