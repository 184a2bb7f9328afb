"""The spindle's speed loop: a PI on the measured speed, at the servo rate, within the motor's
voltage limit.

The motor alone (a voltage-driven d.c. motor) slows under a cutting torque by T / b, b its
back-EMF damping: at 600 rpm (0.24 V) a 1 N tangential force on the 1 mm workpiece radius is
eight times the torque the motor makes there, and the spindle stalls. A lathe's spindle drive
holds its speed; this loop does the same with what the machine has: the programmed voltage as
feed-forward (the no-load speed it makes is the target), plus a PI on the speed error whose zero
cancels the motor's pole (ki = kp / tau) and whose crossover is ``bandwidth_rad_s`` (kp =
bandwidth x J / g, g the motor's torque per volt, J the spindle's inertia), the sum limited to
the actuator's voltage range with the integral held while it saturates.
"""

from __future__ import annotations

import math

BANDWIDTH_RAD_S = 60.0
"""The speed loop's crossover [rad/s]: about 10 Hz, a tenth of the 5 ms servo's Nyquist
frequency (628 rad/s); the servo period's delay costs 60 x 0.005 = 0.3 rad (17 deg) of phase."""


class SpindleSpeedLoop:
    """A PI speed loop around the spindle motor, designed from the compiled machine.

    Attributes:
        kp: proportional gain [V per rad/s].
        ki: integral gain [V per rad] (kp over the motor's time constant).
        v_max: the actuator's voltage limit [V].
    """

    def __init__(self, machine, period_s: float, bandwidth_rad_s: float = BANDWIDTH_RAD_S):
        motor = machine.spindle_motor()
        self.gain = motor["gain_nm_per_v"]
        self.damping = motor["back_emf_damping_nm_s"]
        inertia = machine.spindle_inertia_kg_m2()
        self.kp = bandwidth_rad_s * inertia / self.gain
        self.ki = self.kp / (inertia / self.damping)
        lo, hi = machine.model.actuator_ctrlrange[machine.spindle_actuator]
        self.v_max = float(min(abs(lo), abs(hi))) if hi > lo else math.inf
        self.period_s = period_s
        self.reset()

    def reset(self) -> None:
        self._integral_v = 0.0

    def target_rad_s(self, feedforward_v: float) -> float:
        """The no-load speed of the programmed voltage: the speed the loop holds [rad/s]."""
        return feedforward_v * self.gain / self.damping

    def voltage(self, feedforward_v: float, speed_rad_s: float) -> float:
        """The motor voltage for this servo period [V]; 0 (and the integral cleared) when the
        program stops the spindle."""
        if feedforward_v == 0.0:
            self.reset()
            return 0.0
        error = self.target_rad_s(feedforward_v) - speed_rad_s
        integral = self._integral_v + self.ki * error * self.period_s
        v = feedforward_v + self.kp * error + integral
        if abs(v) <= self.v_max:
            self._integral_v = integral
            return v
        # saturated: hold the integral unless this error brings the voltage back in range
        if (v > 0) != (error > 0):
            self._integral_v = integral
        return math.copysign(self.v_max, v)
