"""The error sources that make real parts rough and out of round, each switchable.

Pure numerics (numpy). Values and their sources: model/README.md, "Error sources".

- ``spindle``: spindle error motion (ISO 230-7) of the coreless motor's ball bearings at the
  tool (the sensitive direction, fixed: a lathe). Synchronous radial error: a once-per-revolution
  runout (the rotor's and chuck's eccentricity: the part comes out round about the axis it was
  turned on, so the LSCI takes it) and the bearing form's 2, 3 and 5 UPR; asynchronous radial
  error: the miniature bearing's defect frequencies (cage FTF, outer-race BPFO, inner-race
  BPFI, from its geometry) with phases that wander, and band-limited noise; axial error motion:
  once per revolution and asynchronous. The radius the tool cuts is its radius less the
  axis's displacement towards it; the axial error shifts where along the pin it cuts.
- ``compliance``: the tool post on its own stiffness in MuJoCo (``tool_post`` joint in
  model/microlathe.xml); the cut's thrust force pushes it away from the part. The slides'
  compliance (their pre-sliding contacts) is always in the model; the servo corrects what the
  encoders see of it, not the tool post's.
- ``edge``: the diamond's edge radius r_e: below the minimum chip thickness h_min = ratio x
  r_e the edge ploughs, the material springs back and is not removed (Brammertz's roughness
  floor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

SOURCES = ("spindle", "compliance", "edge")
"""Every error source, in the order reports show them."""


@dataclass(frozen=True)
class BearingGeometry:
    """A miniature deep-groove ball bearing (683 class: 3 x 7 x 3 mm): the defect frequencies
    of a race rotating at ``f_r`` are FTF = f_r/2 (1 - k), BPFO = n f_r/2 (1 - k), BPFI =
    n f_r/2 (1 + k), k = (d / D) cos(alpha)."""

    balls: int = 7
    ball_mm: float = 1.0
    pitch_mm: float = 5.0
    contact_deg: float = 0.0

    def frequencies_hz(self, f_r_hz: float) -> dict[str, float]:
        k = self.ball_mm / self.pitch_mm * math.cos(math.radians(self.contact_deg))
        return {"ftf": f_r_hz / 2 * (1 - k), "bpfo": self.balls * f_r_hz / 2 * (1 - k),
                "bpfi": self.balls * f_r_hz / 2 * (1 + k)}


@dataclass(frozen=True)
class SpindleErrorMotion:
    """Radial (at the tool) and axial error motion of the spindle [um].

    Attributes:
        synchronous_um: UPR -> amplitude of the radial synchronous error motion.
        asynchronous_um: defect ("ftf", "bpfo", "bpfi") -> amplitude of its radial component.
        noise_um: RMS of band-limited radial noise (below ``noise_bandwidth_hz``).
        axial_synchronous_um: once-per-revolution axial error motion.
        axial_asynchronous_um: RMS of band-limited axial noise.
        nominal_rpm: the speed the defect frequencies are computed at (they scale with it);
            None: the machine's rated speed (a cut sets it: the programmed speed, else
            ``Machine.spindle_rated_rpm``).
        bearing: its geometry.
        seed: the phases and the noise.
    """

    synchronous_um: dict = field(default_factory=lambda: {1: 2.0, 2: 0.1, 3: 0.07, 5: 0.05})
    asynchronous_um: dict = field(default_factory=lambda: {"ftf": 0.05, "bpfo": 0.1,
                                                          "bpfi": 0.05})
    noise_um: float = 0.05
    noise_bandwidth_hz: float = 2000.0
    axial_synchronous_um: float = 0.1
    axial_asynchronous_um: float = 0.1
    nominal_rpm: float | None = None
    bearing: BearingGeometry = field(default_factory=BearingGeometry)
    seed: int = 0

    def scaled(self, factor: float) -> SpindleErrorMotion:
        """Every amplitude times ``factor`` but the once-per-revolution runout's."""
        sync = {k: (v if k == 1 else v * factor) for k, v in self.synchronous_um.items()}
        return SpindleErrorMotion(
            synchronous_um=sync,
            asynchronous_um={k: v * factor for k, v in self.asynchronous_um.items()},
            noise_um=self.noise_um * factor, noise_bandwidth_hz=self.noise_bandwidth_hz,
            axial_synchronous_um=self.axial_synchronous_um * factor,
            axial_asynchronous_um=self.axial_asynchronous_um * factor,
            nominal_rpm=self.nominal_rpm, bearing=self.bearing, seed=self.seed)


class SpindleErrorSignal:
    """A :class:`SpindleErrorMotion` made into signals of the spindle's angle and of time."""

    def __init__(self, motion: SpindleErrorMotion, duration_s: float) -> None:
        self.motion = motion
        rng = np.random.default_rng(motion.seed)
        self.sync = [(k, a, rng.uniform(0, 2 * math.pi))
                     for k, a in sorted(motion.synchronous_um.items())]
        if motion.nominal_rpm is None:
            raise ValueError("SpindleErrorMotion.nominal_rpm is not set (the cut sets it from "
                             "the programmed speed or the machine's rated speed)")
        f_r = motion.nominal_rpm / 60.0
        freqs = motion.bearing.frequencies_hz(f_r)
        self.asyn = [(freqs[name], a, rng.uniform(0, 2 * math.pi))
                     for name, a in sorted(motion.asynchronous_um.items())]
        self.axial_phase = rng.uniform(0, 2 * math.pi)
        # band-limited noise: a sum of sines of random phase, flat below the bandwidth
        n = 64
        self.noise_f = rng.uniform(1.0, motion.noise_bandwidth_hz, n)
        self.noise_p = rng.uniform(0, 2 * math.pi, (2, n))
        self.noise_a = math.sqrt(2.0 / n)  # each sine's amplitude for a unit RMS sum
        self.duration_s = duration_s
        # the parts that depend on time alone, tabulated at 50 kHz (25 samples a period of the
        # noise's top frequency; linear interpolation between them is within 1 % of it)
        self.table_dt = 2e-5
        grid = np.arange(0.0, duration_s + 2 * self.table_dt, self.table_dt)
        radial = sum((a * np.cos(2 * math.pi * f * grid + ph) for f, a, ph in self.asyn),
                     np.zeros_like(grid))
        self.radial_t = radial + self._noise(grid, 0, motion.noise_um)
        self.axial_t = self._noise(grid, 1, motion.axial_asynchronous_um)
        self.bound_um = (sum(abs(a) for _, a, _ in self.sync) + sum(abs(a) for _, a, _ in
                         self.asyn) + float(np.max(np.abs(self.radial_t - radial), initial=0)))

    def _noise(self, t, row: int, rms: float):
        if rms == 0:
            return np.zeros_like(t)
        out = np.zeros_like(t)
        for f, p in zip(self.noise_f, self.noise_p[row], strict=True):
            out += np.sin(2 * math.pi * f * t + p)
        return rms * self.noise_a * out

    def _at(self, table: np.ndarray, t: np.ndarray) -> np.ndarray:
        x = np.clip(t / self.table_dt, 0.0, table.size - 1.000001)
        i = x.astype(int)
        w = x - i
        return table[i] * (1 - w) + table[i + 1] * w

    def radial_um(self, theta, t):
        """The axis's displacement towards the tool [um] at spindle angle ``theta`` [rad] and
        time ``t`` [s] (arrays of one shape, t within the duration)."""
        theta, t = np.asarray(theta, dtype=float), np.asarray(t, dtype=float)
        out = self._at(self.radial_t, t)
        for k, a, ph in self.sync:
            out = out + a * np.cos(k * theta + ph)
        return out

    def axial_um(self, theta, t):
        """The axis's displacement towards the chuck [um]."""
        theta, t = np.asarray(theta, dtype=float), np.asarray(t, dtype=float)
        m = self.motion
        return m.axial_synchronous_um * np.cos(theta + self.axial_phase) + self._at(
            self.axial_t, t)


@dataclass(frozen=True)
class ToolEdge:
    """The diamond's cutting edge: radius and the minimum chip thickness it can cut."""

    radius_nm: float = 50.0
    min_chip_ratio: float = 0.25

    @property
    def min_chip_um(self) -> float:
        return self.radius_nm * self.min_chip_ratio * 1e-3


@dataclass(frozen=True)
class ErrorSources:
    """Which error sources are on, with their models."""

    spindle: SpindleErrorMotion | None = None
    compliance: bool = False
    edge: ToolEdge | None = None

    @classmethod
    def parse(cls, names: str | None, seed: int = 0) -> ErrorSources:
        """``"all"``, ``"none"`` or a comma-separated list of :data:`SOURCES`."""
        from microlathe_sim.errors import MicrolatheError

        text = (names or "none").strip().lower()
        chosen = set(SOURCES) if text == "all" else set() if text in ("none", "") else {
            n.strip() for n in text.split(",") if n.strip()}
        bad = chosen - set(SOURCES)
        if bad:
            raise MicrolatheError(f"--error-sources: unknown source '{sorted(bad)[0]}' (choose "
                                  f"from {', '.join(SOURCES)}, all or none)")
        return cls(spindle=SpindleErrorMotion(seed=seed) if "spindle" in chosen else None,
                   compliance="compliance" in chosen,
                   edge=ToolEdge() if "edge" in chosen else None)

    @property
    def names(self) -> list[str]:
        on = {"spindle": self.spindle is not None, "compliance": self.compliance,
              "edge": self.edge is not None}
        return [n for n in SOURCES if on[n]]

    def label(self) -> str:
        return "+".join(self.names) or "none"


PLAUSIBLE = {
    # the bearing's radial clearance (ABIS miniature catalogue, standard MC3 group: 8-13 um):
    # error motion beyond its lower end would mean a worn or loose bearing
    "spindle_um": 8.0,
    # the low end of the loop stiffness assumed for desktop machine tools (0.2-5 N/um)
    "stiffness_n_per_um": 0.2,
    # the blunt end of new single-crystal diamond edges (20-100 nm) times the 0.25 ratio
    "min_chip_um": 0.1 * 0.25,
}
"""Where each source stops being plausible for this machine class (model/README.md)."""


def spindle_amplitude_um(motion: SpindleErrorMotion) -> float:
    """The spindle's roundness-making error motion: the 2+ UPR form, the asynchronous
    components and the noise's RMS, summed [um] (the runout is an eccentricity)."""
    return (sum(v for k, v in motion.synchronous_um.items() if k != 1)
            + sum(motion.asynchronous_um.values()) + motion.noise_um)
