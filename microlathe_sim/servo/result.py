"""Results of a run: arrays at servo rate, and a physics-rate trace of a chosen window."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class AxisTrace:
    """One axis at servo rate; every array has shape (n,) with n = ticks + 1.

    Sample k is taken at ``time_s[k]``: the encoder is read, the controller computes
    ``command[k]`` and the drive executes it during the next servo period (the last sample's
    command is computed but not applied). ``error_um`` is reference minus true position, the
    following error used for evaluation; ``measured_error_um`` is what the servo saw.
    """

    reference_um: np.ndarray
    measured_um: np.ndarray
    true_um: np.ndarray
    command: np.ndarray
    mode: np.ndarray  # drive mode of the cycle started at sample k: 0 idle, 1 fine, 2 step
    move_um: np.ndarray  # commanded move d of that cycle [um]

    @property
    def error_um(self) -> np.ndarray:
        return self.reference_um - self.true_um

    @property
    def measured_error_um(self) -> np.ndarray:
        return self.reference_um - self.measured_um


@dataclass
class CycleTrace:
    """Physics-rate record of a window: shape (m,) arrays per axis, (m,) time."""

    time_s: np.ndarray
    phase: np.ndarray
    extension_um: dict[str, np.ndarray]
    clamp_engaged: dict[str, np.ndarray]
    main_um: dict[str, np.ndarray]
    clamp_stage_um: dict[str, np.ndarray]
    feed_force_n: dict[str, np.ndarray]


@dataclass
class RunResult:
    """What a run returns. ``time_s`` shape (n,); ``qpos`` shape (n, nq) for poses."""

    time_s: np.ndarray
    axes: dict[str, AxisTrace]
    spindle_speed_rad_s: np.ndarray
    qpos: np.ndarray
    sim_s: float
    wall_s: float
    timestep_s: float
    servo_period_s: float
    trace: CycleTrace | None = None
    meta: dict = field(default_factory=dict)
    phase_strides: tuple[int, ...] = (1, 1, 1, 1)
    """Each drive phase's physics step in timesteps (``Machine.phase_strides``)."""

    @property
    def rtf(self) -> float:
        """Real-time factor: simulated seconds per wall-clock second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    @property
    def spindle_speed_rpm(self) -> np.ndarray:
        return self.spindle_speed_rad_s * 60.0 / (2 * np.pi)


def jsonable(obj):
    """``json.dumps(default=...)`` for numpy scalars and arrays."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj)}")


def strict(obj):
    """``obj`` made strictly JSON-able: numpy values as Python ones, NaN and infinities as
    ``None`` (``null``), which strict parsers accept; bare ``NaN`` is not JSON."""
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if hasattr(obj, "items") and not isinstance(obj, str | bytes):  # other mappings
        return strict(dict(obj.items()))
    return obj


def dumps(obj, **kwargs) -> str:
    """JSON text of ``obj`` with no NaN or Infinity in it (see :func:`strict`)."""
    return json.dumps(strict(obj), allow_nan=False, default=jsonable, **kwargs)
