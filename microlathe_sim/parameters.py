"""The registry of named settings: each setting's public name, where its value goes, its
kind and its valid range, in one place.

Pure data and checks (no MuJoCo, no numpy): the command line's ``--help`` lists it, a study
spec and ``--set`` are checked against it (:mod:`microlathe_sim.settings`), and
:class:`~microlathe_sim.machine.MachineParams` validates its fields with the same bounds
(:func:`machine_param`), so that the Python API and the command line refuse the same values.

Each name says where its value goes:

* ``machine``: a :class:`~microlathe_sim.machine.MachineParams` field, applied to the ``MjSpec``
  before compiling (joint frictionloss, actuator gains, geom masses, numerics);
* ``run``: a :class:`~microlathe_sim.servo.RunConfig` field;
* ``pi`` / ``rm`` / ``ilc`` / ``dob`` / ``ff`` / ``ccc``: a keyword argument of a
  controller's constructor;
* ``ctl``: a keyword of a user's ``module:Name`` controller (``ctl.KEY``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from microlathe_sim.errors import MicrolatheError


@dataclass(frozen=True)
class Param:
    """A named setting.

    Attributes:
        name: the public name (``guide.friction``).
        target: ``machine``, ``run``, ``pi`` or ``rm``.
        field: the field or keyword it sets.
        kind: ``float``, ``int``, ``bool``, ``str`` or ``optional_float`` (accepts ``none``).
        lower: lower bound; ``lower_open`` makes it exclusive.
        upper: upper bound (inclusive) or None.
        choices: allowed values for ``str``/``int``.
        doc: meaning and unit.
    """

    name: str
    target: str
    field: str
    kind: str = "float"
    lower: float | None = 0.0
    lower_open: bool = True
    upper: float | None = None
    choices: tuple = ()
    doc: str = ""

    def parse(self, value, where: str = "") -> object:
        """Convert and check a value (text or number); raise MicrolatheError naming it."""
        label = f"{where}{self.name}"
        if self.kind == "auto":  # a user controller's own argument: a number, bool or text
            return _auto(value, label)
        if self.kind == "bool":
            if isinstance(value, bool):
                return value
            text = str(value).strip().lower()
            if text in ("1", "true", "yes", "on"):
                return True
            if text in ("0", "false", "no", "off"):
                return False
            raise MicrolatheError(f"{label} must be true or false, got {value!r}")
        if self.kind == "str":
            text = str(value).strip()
            if self.choices and text not in self.choices:
                raise MicrolatheError(
                    f"{label} must be one of {', '.join(self.choices)}, got {value!r}")
            return text
        if self.kind == "optional_float" and str(value).strip().lower() in ("none", "null", ""):
            return None
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise MicrolatheError(f"{label} must be a number, got {value!r}") from None
        self._check_finite(number, value, label)
        if self.kind == "int":
            try:
                number = _int(number)
            except ValueError:
                raise MicrolatheError(f"{label} must be a whole number, got {value!r}") from None
        if self.choices and number not in self.choices:
            raise MicrolatheError(
                f"{label} must be one of {', '.join(map(str, self.choices))}, got {value!r}")
        self.check_bound(number, label)
        return number

    @property
    def valid_range(self) -> str:
        """The documented range, e.g. ``(0, 2]`` or ``[0, 20]``; empty for choices and bools."""
        if self.kind in ("bool", "str") or self.choices:
            return ""
        bracket = "(" if self.lower_open else "["
        lo = "(-inf" if self.lower is None else f"{bracket}{self.lower:g}"
        hi = "inf)" if self.upper is None else f"{self.upper:g}]"
        return f"{lo}, {hi}"

    def _check_finite(self, number: float, value, label: str) -> None:
        if not math.isfinite(number):
            rng = f" (valid range {self.valid_range})" if self.valid_range else ""
            raise MicrolatheError(f"{label} must be finite{rng}, got {value!r}")

    def check_number(self, value, label: str | None = None) -> None:
        """Refuse a value that is not a finite number inside the range (a number given from
        Python, e.g. a :class:`~microlathe_sim.machine.MachineParams` field)."""
        label = label or self.name
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise MicrolatheError(f"{label} must be a number, got {value!r}")
        self._check_finite(float(value), value, label)
        self.check_bound(float(value), label)

    def check_bound(self, number: float, label: str | None = None) -> None:
        label = label or self.name
        valid = f" (valid range {self.valid_range})"
        if self.lower is not None:
            if self.lower_open and number <= self.lower:
                raise MicrolatheError(f"{label} must be > {self.lower:g}{valid}, got {number:g}")
            if not self.lower_open and number < self.lower:
                raise MicrolatheError(f"{label} must be >= {self.lower:g}{valid}, got {number:g}")
        if self.upper is not None and number > self.upper:
            raise MicrolatheError(f"{label} must be <= {self.upper:g}{valid}, got {number:g}")


def _int(value) -> int:
    f = float(value)
    if f != int(f):
        raise ValueError
    return int(f)


_P = Param
REGISTRY: dict[str, Param] = {p.name: p for p in [
    _P("guide.friction", "machine", "guide_friction", upper=2.0,
       doc="friction coefficient mu of the guide-ways [-]"),
    _P("guide.preload_n", "machine", "guide_preload_n", upper=100.0,
       doc="guide thrust P on a main slide [N] (paper: about 3 N)"),
    _P("clamp.force_n", "machine", "clamp_force_n", upper=190.0,
       doc="engaged clamp normal force [N] (at most the clamp PZT's 190 N blocking force)"),
    _P("clamp.release_force_n", "machine", "clamp_release_force_n", lower_open=False,
       upper=190.0, doc="residual normal force of the released clamp [N]"),
    _P("pzt.stiffness_n_per_m", "machine", "pzt_stiffness_n_per_m", lower=1e5, upper=1e8,
       doc="effective feed-PZT stiffness [N/m] (the stack alone: 2.4e7; the explicit "
           "stiffness is stable at 5 us up to (2/dt)^2 x the 1.8 g z stage = 2.9e8)"),
    _P("pzt.damping_n_s_per_m", "machine", "pzt_damping_n_s_per_m", lower_open=False,
       upper=1e4, doc="feed-PZT internal damping [N s/m]"),
    _P("pzt.stroke_um", "machine", "pzt_stroke_um", upper=6.5,
       doc="full-step extension swing [um] (at most the 6.5 um range)"),
    _P("pzt.hysteresis", "machine", "pzt_hysteresis", kind="bool", lower=None,
       doc="feed-PZT hysteresis on/off"),
    _P("pzt.hysteresis_ratio", "machine", "pzt_hysteresis_ratio", lower_open=False, upper=0.45,
       doc="hysteresis loop width over excursion at full step [-]"),
    _P("slide.mass_kg", "machine", "slide_mass_kg", lower=1e-3, lower_open=False, upper=1.0,
       doc="mass of each main slide's plate [kg] (a gram to a kilogram)"),
    _P("encoder.resolution_um", "machine", "encoder_resolution_um", upper=100.0,
       doc="encoder count [um] (paper: 0.0625)"),
    _P("sim.timestep_s", "machine", "timestep_s", lower=1e-8, lower_open=False, upper=2.5e-5,
       doc="physics timestep [s] (the feed PZT diverges at 5e-5; below 1e-8 a second is more "
           "than 1e8 steps, and a drive cycle's steps overflow MuJoCo's step count)"),
    _P("sim.preset", "machine", "preset", kind="str", lower=None,
       choices=("default", "reference", "coarse", "fast"),
       doc="stepping: default (pre-sliding elements, Euler, 2.5 us in the release, 5 us in the "
           "cycle's other phases), reference (the same at "
           "0.625 us, converged), coarse (the same at 5 us), fast (rigid contacts, 10 us, "
           "PGS); each one's error in model/README.md"),
    _P("sim.phase_strides", "machine", "phase_strides", kind="str", lower=None,
       doc="the multiple of sim.timestep_s each of the drive cycle's 4 phases is stepped at, "
           "e.g. 1,2,2,2 (the shipped: the release at the timestep, the rest at twice it); "
           "1,1,1,1 steps every phase at the timestep"),
    _P("guide.presliding_um", "machine", "guide_presliding_um", lower_open=False, upper=20.0,
       doc="pre-sliding distance of the guide contacts at breakaway [um]; 0 = rigid Coulomb"),
    _P("guide.static_ratio", "machine", "guide_static_ratio", lower=1.0, lower_open=False,
       upper=5.0, doc="breakaway over kinetic friction [-] (needs sim.friction=stribeck)"),
    _P("guide.stribeck_velocity_mm_s", "machine", "guide_stribeck_velocity_mm_s", upper=100.0,
       doc="Stribeck velocity of the fall to kinetic friction [mm/s] (sim.friction=stribeck)"),
    _P("guide.presliding_law", "machine", "guide_presliding_law", kind="str", lower=None,
       choices=("maxwell2", "maxwell8"),
       doc="form of the pre-sliding curve: maxwell2 (two Maxwell-slip elements, shipped), "
           "maxwell8 (eight on a smooth curve); same distance and initial stiffness"),
    _P("drive.sequence", "run", "drive_sequence", kind="str", lower=None,
       choices=("smooth", "threshold"),
       doc="step sequence: smooth (feed PZT first, steps sized for the spring-back: a "
           "monotone move curve) or threshold (fine below drive.fine_threshold_um, else a "
           "step of the commanded swing: the earlier drive, a hole near 0.5 um)"),
    _P("sim.friction", "run", "friction", kind="str", lower=None,
       choices=("native", "stribeck"),
       doc="native: MuJoCo friction rows, static = kinetic; stribeck: per-step breakaway"),
    _P("encoder.noise_um", "run", "encoder_noise_um", lower_open=False, upper=10.0,
       doc="encoder noise standard deviation [um]"),
    _P("servo.period_s", "run", "servo_period_s", lower=5e-3, lower_open=False, upper=1.0,
       doc="servo period [s], a whole number of 5 ms cycles"),
    _P("drive.command_gain_um", "run", "command_gain_um", upper=100.0,
       doc="commanded move per unit of u [um], both axes (default: each axis's calibrated)"),
    _P("drive.command_gain_z_um", "run", "command_gain_z_um", upper=100.0,
       doc="the z axis's commanded move per unit of u [um] (over drive.command_gain_um)"),
    _P("drive.command_latency_s", "run", "command_latency_s", lower_open=False,
       upper=4.9975e-3, doc="delay from the encoder sample to the start of the drive cycle "
                            "executing its command [s] (a whole number of timesteps below "
                            "the 5 ms cycle; model: 1.35e-3)"),
    _P("drive.fine_threshold_um", "run", "fine_threshold_um", lower_open=False, upper=6.5,
       doc="moves below this use the feed PZT alone [um] (at most the PZT's range)"),
    _P("spindle.speed_loop", "run", "spindle_speed_loop", kind="bool", lower=None,
       doc="a program's spindle held at its programmed speed by a PI on the measured speed "
           "(true) or driven by its voltages alone (false)"),
    _P("spindle.voltage_v", "run", "spindle_voltage_v", lower_open=False, upper=6.0,
       doc="spindle motor voltage [V]"),
    _P("pi.kp", "pi", "kp", lower_open=False, upper=100.0,
       doc="PI proportional gain [command/um]"),
    _P("pi.ki", "pi", "ki", lower_open=False, upper=1e5, doc="PI integral gain of eq. 1 [1/s]"),
    _P("pi.dead_zone_um", "pi", "dead_zone_um", lower_open=False, upper=100.0,
       doc="error dead band subtracted from the error [um]"),
    _P("pi.dead_band_compensation", "pi", "dead_band_compensation", lower_open=False,
       upper=10.0, doc="constant added in the command's direction [command]"),
    _P("pi.output_limit", "pi", "output_limit", kind="optional_float", upper=1e3,
       doc="PI output saturation [command]; none = unlimited; default: the drive's full stroke"),
    _P("rm.omega_n", "rm", "omega_n", upper=2000.0,
       doc="natural frequency of Hd [rad/s] (the 200 Hz servo's Nyquist frequency: 628)"),
    _P("rm.alpha1", "rm", "alpha1", lower=1e-9, lower_open=False, upper=1.0,
       doc="eq. 10 alpha1 used in the design (paper: 6.67e-6)"),
    _P("rm.alpha2", "rm", "alpha2", lower=1e-6, lower_open=False, upper=10.0,
       doc="eq. 10 alpha2 used in the design (paper: 0.0033)"),
    _P("rm.order", "rm", "order", kind="int", choices=(1, 2, 3), doc="order of Hd (eqs. 7-9)"),
    _P("rm.discretization", "rm", "discretization", kind="str", lower=None,
       choices=("paper", "forward", "backward", "tustin", "zoh", "matched"),
       doc="how R(s) is discretised; paper = eq. 12"),
    _P("rm.output_limit", "rm", "output_limit", kind="optional_float", upper=1e3,
       doc="RM output saturation [command]; none = unlimited; default: the drive's full stroke"),
    _P("ilc.gain", "ilc", "gain", upper=2.0,
       doc="learning gain of pi_ilc/rm_ilc [um of reference correction per um of error]"),
    _P("ilc.lead", "ilc", "lead", kind="int", lower=0, lower_open=False, upper=50,
       doc="phase lead of the learning [servo samples] (the loop's delay)"),
    _P("ilc.q_taps", "ilc", "q_taps", kind="int", lower=1, lower_open=False, upper=101,
       doc="width of the zero-phase robustness filter Q [samples, odd]"),
    _P("ilc.max_correction_um", "ilc", "max_correction_um", upper=50.0,
       doc="bound of the learned reference correction [um]"),
    _P("dob.q_bandwidth", "dob", "q_bandwidth", upper=600.0,
       doc="bandwidth of pi_dob/rm_dob's Q filter [rad/s] (below the 628 rad/s Nyquist)"),
    _P("dob.alpha1", "dob", "alpha1", lower=1e-9, lower_open=False, upper=1.0,
       doc="the observer's nominal eq. 10 alpha1 (default 6.67e-6)"),
    _P("dob.alpha2", "dob", "alpha2", lower=1e-6, lower_open=False, upper=10.0,
       doc="the observer's nominal eq. 10 alpha2 (default 0.0033)"),
    _P("ff.ff1", "ff", "ff1", lower_open=False, upper=2.0,
       doc="velocity feedforward gain of pi_ff/rm_ff (1: the model's inverse, LinuxCNC's FF1)"),
    _P("ff.ff2", "ff", "ff2", lower_open=False, upper=10.0,
       doc="acceleration feedforward gain (1: eq. 10's alpha1 term, LinuxCNC's FF2)"),
    _P("ff.preview_s", "ff", "preview_s", lower=-0.05, lower_open=False, upper=0.05,
       doc="how far ahead the feedforward reads the reference [s] (default: the command "
           "latency plus half a servo period)"),
    _P("ff.alpha1", "ff", "alpha1", lower_open=False, upper=1.0,
       doc="the feedforward's eq. 10 alpha1 (default 6.67e-6)"),
    _P("ff.alpha2", "ff", "alpha2", lower=1e-6, lower_open=False, upper=10.0,
       doc="the feedforward's eq. 10 alpha2, used without a drive curve (default 0.0033)"),
    _P("ff.drive_curve", "ff", "drive_curve", kind="bool", lower=None,
       doc="the velocity term through the drive's curve identified on the machine "
           "(drive-curve; true) or eq. 10's alpha2 (false)"),
    _P("ccc.gain", "ccc", "gain", lower_open=False, upper=20.0,
       doc="cross-coupled contour control's gain (ccc_pi, ccc_rm): the contour error falls "
           "by 1 / (1 + gain) where the axes follow"),
]}


MAX_STEPS = 1e9
"""Physics steps one command (or one study sample) may take (about 2 hours at this machine's
speed)."""


def registry_help() -> str:
    """Every registry name with its valid range or choices, for ``--help``."""
    parts = []
    for p in REGISTRY.values():
        if p.choices:
            parts.append(f"{p.name} {{{','.join(map(str, p.choices))}}}")
        elif p.kind == "bool":
            parts.append(f"{p.name} {{true,false}}")
        else:
            parts.append(f"{p.name} {p.valid_range}")
    return ", ".join(parts)


def _auto(value, label: str):
    """A user controller's argument as written: an int, a float, true/false, none, or text."""
    if not isinstance(value, str):
        return value
    text = value.strip()
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    for conv in (int, float):
        try:
            number = conv(text)
        except ValueError:
            continue
        if isinstance(number, float) and not math.isfinite(number):
            raise MicrolatheError(f"{label} must be finite, got '{text}'")
        return number
    return text


USER_PREFIX = "ctl."
"""``--set ctl.KEY=VALUE``: keyword ``KEY`` of a user controller (``--controller module:Name``)."""


def lookup(name: str, where: str = "") -> Param:
    if name.startswith(USER_PREFIX) and name[len(USER_PREFIX):].isidentifier():
        return Param(name, "ctl", name[len(USER_PREFIX):], kind="auto", lower=None,
                     doc="keyword argument of the --controller module:Name class")
    try:
        return REGISTRY[name]
    except KeyError:
        raise MicrolatheError(f"{where}unknown parameter '{name}' (known: "
                              f"{', '.join(sorted(REGISTRY))})") from None


def parse_assignments(items: Iterable[str]) -> dict[str, object]:
    """Parse ``NAME=VALUE`` strings (``--set``) into checked values."""
    out: dict[str, object] = {}
    for item in items:
        if "=" not in item:
            raise MicrolatheError(f"--set expects NAME=VALUE, got '{item}'")
        name, value = (s.strip() for s in item.split("=", 1))
        if name in out:
            raise MicrolatheError(f"--set {name} is given twice; give each parameter once")
        out[name] = lookup(name, "--set: ").parse(value, "--set ")
    return out


def machine_param(field: str) -> Param | None:
    """The registry entry of :class:`~microlathe_sim.machine.MachineParams` field ``field``
    (None for a field the registry does not name)."""
    return _MACHINE_FIELDS.get(field)


_MACHINE_FIELDS = {p.field: p for p in REGISTRY.values() if p.target == "machine"}
