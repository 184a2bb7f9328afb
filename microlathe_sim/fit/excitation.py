"""What the logs excite, before anything is fitted: the cycles of each drive regime (fine
moves, steps, saturated steps, reversals, the speeds covered) per log and axis, the command
latency seen by cross-correlating command and encoder increments, and from these which of the
requested parameters the logs can identify at all (the others are reported "not identified"
and keep their start values).

The fittable registry names (:data:`FITTABLE`), and what each needs:

* ``drive.command_gain_um``: moves below the full step (``|u| * gain < stroke``);
* ``pzt.stroke_um``: saturated steps (``|u| * gain >= stroke``), the swing itself;
* ``drive.command_latency_s``: moves whose push straddles a servo sample, so that the split of
  a move over the next two encoder increments shows it (a latency under a quarter cycle ends
  every push before the next sample: invisible at servo rate);
* ``guide.friction``, ``guide.preload_n``, ``pzt.stiffness_n_per_m``: reversals (the dead band
  ``2 F / k`` lost on each; only F / k is seen from position);
* ``guide.presliding_um``: small (fine) moves or reversals;
* ``pzt.hysteresis_ratio``: fine moves and reversals (the loop's width).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from microlathe_sim.fit.replay import Replay

FITTABLE = ("drive.command_gain_um", "pzt.stroke_um", "drive.command_latency_s",
            "guide.friction", "guide.presliding_um", "pzt.hysteresis_ratio",
            "guide.preload_n", "pzt.stiffness_n_per_m")

MIN_MOVES, MIN_REVERSALS = 5, 2
"""The least excitation counted as identifying: 5 cycles of a regime, 2 reversals (one
reversal's dead band is one number; two give it a spread)."""

PUSH_PHASE_S = (2.5e-3, 3.75e-3)
"""The push (phase 2) of a drive cycle, from the cycle's start [s] (machine/drive.py)."""

LATENCY_VISIBLE = (0.05, 0.95)
"""The fraction of a move seen at the first sample after it must lie inside this range for
the latency to be identified (outside, the push ends before or starts after the sample)."""

COUPLINGS = (
    ("guide.friction", "guide.preload_n", "only F = mu P is seen (the dead band 2F/k)"),
    ("guide.friction", "pzt.stiffness_n_per_m", "only F/k is seen from position"),
    ("drive.command_latency_s", "rm.alpha1", "the latency is the delay alpha1 models"),
    ("pzt.stroke_um", "drive.command_gain_um", "swing and gain both scale a step's move"),
    ("guide.presliding_um", "pzt.hysteresis_ratio", "both widen the loop of a reversal"),
)
"""Known couplings of the fittable parameters (a pair and why)."""


@dataclass
class AxisExcitation:
    log: str
    axis: str
    cycles: int
    fine: int
    steps: int
    saturated: int
    reversals: int
    speeds_mm_s: tuple[float, float]
    speed_levels: int
    lag_fraction: float | None
    lag_peak_samples: int | None

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def axis_excitation(replay: Replay, axis: str, nominal: Mapping[str, float]) -> AxisExcitation:
    """The regimes one axis's commands drive, with the start values' gain, stroke and fine
    threshold (the log's own modes are not needed: the command says what the drive did)."""
    u = np.asarray(replay.commands.get(axis, np.zeros(0)), dtype=float)[:-1]
    d = u * nominal["drive.command_gain_um"]
    moving = np.abs(d) > 1e-9
    stroke = nominal.get("full_move_um", nominal["pzt.stroke_um"])  # where the drive saturates
    thr = nominal["drive.fine_threshold_um"]  # small moves below, large ones above
    sign = np.sign(d[moving])
    reversals = int(np.count_nonzero(sign[1:] != sign[:-1]))
    speed = np.abs(np.clip(d[moving], -stroke, stroke)) / replay.period_s * 1e-3
    frac, peak = lag_split(replay, axis)
    return AxisExcitation(
        log=replay.name, axis=axis, cycles=int(u.size), fine=int(np.sum(moving & (abs(d) < thr))),
        steps=int(np.sum(moving & (abs(d) >= thr))), saturated=int(np.sum(abs(d) >= stroke)),
        reversals=reversals,
        speeds_mm_s=(float(speed.min()), float(speed.max())) if speed.size else (0.0, 0.0),
        speed_levels=int(np.unique(np.round(speed, 3)).size), lag_fraction=frac,
        lag_peak_samples=peak)


def lag_split(replay: Replay, axis: str) -> tuple[float | None, int | None]:
    """Cross-correlation of the command with the encoder's increments: the lag (samples) of
    its peak, and the fraction ``a`` of a move that shows at the first sample after the
    command, from the two-tap fit ``dy[k] = c0 u[k] + c1 u[k-1]``, ``a = c0 / (c0 + c1)``
    (None when the axis has no commands or the fit is degenerate)."""
    if axis not in replay.commands:
        return None, None
    u = np.asarray(replay.commands[axis], dtype=float)
    dy = np.diff(replay.measured_um[axis])
    if np.ptp(u) == 0 or dy.size < 4:
        return None, None
    uc, yc = u[:-1] - u[:-1].mean(), dy - dy.mean()
    xc = [float(np.dot(uc[: uc.size - lag], yc[lag:])) for lag in range(min(4, uc.size - 1))]
    peak = int(np.argmax(np.abs(xc)))
    a_mat = np.column_stack([u[1:-1], u[:-2]])
    coef, *_ = np.linalg.lstsq(a_mat, dy[1:], rcond=None)
    total = float(coef.sum())
    if abs(total) < 1e-12:
        return None, peak
    return float(np.clip(coef[0] / total, 0.0, 1.0)), peak


def latency_from_split(fraction: float, cycle_s: float = 5e-3) -> float:
    """The latency for which the push of a cycle started ``latency`` after the sample is
    ``fraction`` done at the next sample (a linear ramp over :data:`PUSH_PHASE_S`)."""
    p0, p1 = PUSH_PHASE_S
    return float(np.clip(cycle_s - p0 - fraction * (p1 - p0), 0.0, cycle_s))


def identified(name: str, total: Mapping[str, int], lag_fraction: float | None) -> str | None:
    """None if the excitation ``total`` identifies ``name``, else why not."""
    moves = total["fine"] + total["steps"] - total["saturated"]
    need = {
        "drive.command_gain_um": (moves >= MIN_MOVES, f"fewer than {MIN_MOVES} moves below "
                                                      "the full step"),
        "pzt.stroke_um": (total["saturated"] >= MIN_MOVES,
                          f"fewer than {MIN_MOVES} saturated (full) steps"),
        "drive.command_latency_s": (
            lag_fraction is not None and LATENCY_VISIBLE[0] < lag_fraction < LATENCY_VISIBLE[1],
            "no move's push straddles a servo sample (the split of a move over two encoder "
            f"increments is {lag_fraction if lag_fraction is None else round(lag_fraction, 3)})"),
        "guide.presliding_um": (total["fine"] >= MIN_MOVES or total["reversals"] >= MIN_REVERSALS,
                                "no small (fine) moves and no reversals"),
        "pzt.hysteresis_ratio": (total["fine"] >= MIN_MOVES
                                 and total["reversals"] >= MIN_REVERSALS,
                                 "needs fine moves and reversals"),
    }
    ok, why = need.get(name, (total["reversals"] >= MIN_REVERSALS,
                              f"fewer than {MIN_REVERSALS} reversals"))
    return None if ok else why


def excitation_report(replays: Sequence[Replay], names: Sequence[str],
                      nominal: Mapping[str, float]) -> dict:
    """Per log and axis the regimes, their totals, the lag split, and for each of ``names``
    identified or why not."""
    rows = [axis_excitation(r, a, nominal) for r in replays for a in r.measured_um]
    total = {k: sum(getattr(x, k) for x in rows)
             for k in ("cycles", "fine", "steps", "saturated", "reversals")}
    fracs = [x.lag_fraction for x in rows if x.lag_fraction is not None]
    frac = float(np.median(fracs)) if fracs else None
    why = {n: identified(n, total, frac) for n in names}
    return {"axes": [x.as_dict() for x in rows], "total": total, "lag_fraction": frac,
            "latency_from_split_s": latency_from_split(frac) if frac is not None else None,
            "identified": [n for n in names if why[n] is None],
            "not_identified": {n: w for n, w in why.items() if w is not None}}
