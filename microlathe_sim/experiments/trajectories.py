"""The paper's four test trajectories (section 4), as references in micrometres.

* ``linear``: 100 um/s with a change of direction at 1.25 s (back to the start at 2.5 s).
* ``sine``: 20 um amplitude, 1 s period. The paper's "20 um of amplitude" is read as the peak
  (+-20 um, 40 um peak to peak); read as peak to peak it would be a 10 um peak, half the speed
  and so half the lag of an ideal loop.
* ``sine_pp``: the same sine with the paper's amplitude read as peak to peak: 10 um peak.
* ``step``: 100 um, applied at t = 0.
* ``circle``: 20 um radius in the plane of the two slides, both axes servoed at once, starting at
  the origin: x = R sin(w t), z = R (1 - cos(w t)), centre (0, R). The paper does not give the
  circle's period; 2 s per turn (63 um/s along the path) is used, comparable to the linear test.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """A test trajectory: references per axis as functions of time, and a default duration."""

    name: str
    default_duration_s: float
    references: Callable[[str], dict[str, Callable[[np.ndarray], np.ndarray]]]
    two_axis: bool = False
    description: str = ""
    period_s: float | None = None  # a periodic reference's period (learning control's trial)
    reversals_s: tuple[float, ...] = ()  # where a ramp turns back (its velocity jumps)
    ramps: bool = False  # a moving reference: the ramp and reversal metrics apply


LINEAR_SPEED_UM_S = 100.0
LINEAR_REVERSAL_S = 1.25
SINE_AMPLITUDE_UM = 20.0
SINE_PERIOD_S = 1.0
STEP_UM = 100.0
CIRCLE_RADIUS_UM = 20.0
CIRCLE_PERIOD_S = 2.0


def linear(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    return LINEAR_SPEED_UM_S * np.where(t <= LINEAR_REVERSAL_S, t, 2 * LINEAR_REVERSAL_S - t)


def sine(t: np.ndarray) -> np.ndarray:
    return SINE_AMPLITUDE_UM * np.sin(2 * np.pi * np.asarray(t, dtype=float) / SINE_PERIOD_S)


def sine_pp(t: np.ndarray) -> np.ndarray:
    """The sine with the paper's "20 um of amplitude" read as peak to peak (10 um peak)."""
    return 0.5 * sine(t)


def step(t: np.ndarray) -> np.ndarray:
    return np.full(np.shape(t), STEP_UM)


def circle_x(t: np.ndarray) -> np.ndarray:
    return CIRCLE_RADIUS_UM * np.sin(2 * np.pi * np.asarray(t, dtype=float) / CIRCLE_PERIOD_S)


def circle_z(t: np.ndarray) -> np.ndarray:
    w = 2 * np.pi / CIRCLE_PERIOD_S
    return CIRCLE_RADIUS_UM * (1 - np.cos(w * np.asarray(t, dtype=float)))


CIRCLE_CENTRE_UM = {"x": 0.0, "z": CIRCLE_RADIUS_UM}

TRAJECTORIES = {
    "linear": Trajectory("linear", 2 * LINEAR_REVERSAL_S, lambda axis: {axis: linear},
                         description="100 um/s, reversal at 1.25 s",
                         reversals_s=(LINEAR_REVERSAL_S,), ramps=True),
    "sine": Trajectory("sine", 2.0, lambda axis: {axis: sine},
                       description="20 um amplitude, 1 s period", period_s=SINE_PERIOD_S,
                       ramps=True),
    "sine_pp": Trajectory("sine_pp", 2.0, lambda axis: {axis: sine_pp},
                          description="10 um peak (20 um peak to peak), 1 s period",
                          period_s=SINE_PERIOD_S, ramps=True),
    "step": Trajectory("step", 1.5, lambda axis: {axis: step}, description="100 um step"),
    "circle": Trajectory("circle", CIRCLE_PERIOD_S, lambda axis: {"x": circle_x, "z": circle_z},
                         two_axis=True, description="20 um radius, 2 s per turn, x-z plane",
                         period_s=CIRCLE_PERIOD_S, ramps=True),
}


START_S = 0.1
"""The tracking metrics start here: the reference is under way (the paper's figures start
moving at once; the loop's first samples are its start-up)."""

REVERSAL_WINDOW_S = 0.1
"""Half-width of the window around a reversal that the ramp metric leaves out and the reversal
metric takes."""


def ramp_and_reversal_masks(traj: Trajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the samples the ramp metric takes (after :data:`START_S`, outside
    +-:data:`REVERSAL_WINDOW_S` of each reversal) and the reversal metric takes (inside)."""
    t = np.asarray(t, dtype=float)
    near = np.zeros(t.shape, dtype=bool)
    for tr in traj.reversals_s:
        near |= np.abs(t - tr) <= REVERSAL_WINDOW_S + 1e-12
    after = t >= START_S - 1e-12
    return after & ~near, after & near


def reversal_bound_um(dv_um_s: float, period_s: float) -> float:
    """The swing of the error at a reversal of any loop that only reacts, sampled every
    ``period_s``: the reference's velocity jumps by ``dv_um_s`` and the slide goes on at its
    old velocity for at least one period, so the error changes by dv x T before any
    correction can act [um] (from the ramp's lag e0 to e0 - dv x T: the largest |error| at the
    reversal is at least |e0 - dv x T|, not dv x T itself)."""
    return abs(dv_um_s) * period_s


def radial_error_um(x_um: np.ndarray, z_um: np.ndarray) -> np.ndarray:
    """Distance from the circle's centre minus its radius, for positions on the x-z plane."""
    cx, cz = CIRCLE_CENTRE_UM["x"], CIRCLE_CENTRE_UM["z"]
    return np.hypot(np.asarray(x_um) - cx, np.asarray(z_um) - cz) - CIRCLE_RADIUS_UM
