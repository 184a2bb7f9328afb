"""Plots of a study: the indices and, for a two-parameter grid, the response surface.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from microlathe_sim.files import save_figure
from microlathe_sim.output import palette
from microlathe_sim.study.analysis import metric_matrix
from microlathe_sim.study.spec import StudySpec


def _quiet(fn, values) -> float:
    """``fn`` (nanmean, nanmin, nanmax) of a cell; a cell of failed samples only is NaN, with
    no RuntimeWarning on stderr (the command's output is one line)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(fn(values))

_SUFFIX_UNITS = (("omega_n", "rad/s"), ("_n_per_m", "N/m"), ("_mm_s", "mm/s"), ("_um", "um"),
                 ("_nm", "nm"),
                 ("_kg", "kg"), ("_n", "N"), ("_s", "s"), ("_rpm", "rpm"),
                 ("_magnitude", "1"))


def unit_of(name: str) -> str:
    """The unit a metric or parameter name carries in its suffix (the project's naming);
    '1' for a dimensionless number, '' when the name does not say."""
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return {"guide.friction": "1", "guide.static_ratio": "1", "pi.kp": "1",
            "pi.ki": "1/s"}.get(name, "")


METRIC_TITLES = {
    "max_abs_error_um": "largest following error",
    "tracking_max_abs_error_um": "largest following error after 0.1 s",
    "ramp_max_abs_error_um": "largest error along the ramps",
    "reversal_max_abs_error_um": "largest error at the reversals",
    "rms_error_um": "RMS following error",
    "steady_state_error_um": "steady-state error (mean of the last 0.5 s)",
    "steady_state_max_abs_error_um": "largest error over the last 0.5 s",
    "oscillation_pp_um": "oscillation, peak to peak, last 0.5 s",
    "overshoot_um": "overshoot of the step",
    "radial_error_max_um": "largest radial error (circle)",
    "radial_error_rms_um": "RMS radial error (circle)",
    "last_period_rms_error_um": "RMS error over the last period",
    "last_period_max_abs_error_um": "largest error over the last period",
    "rm_max_pole_magnitude": "largest closed-loop pole |z| (linear analysis)",
}
"""What a study's metrics are called in the figures' titles and axes (the unit from the name's
suffix, ``unit_of``)."""


def _label(name: str) -> str:
    u = unit_of(name)
    title = METRIC_TITLES.get(name.rsplit(".", 1)[-1], name)
    return f"{title} [{u}]" if u else title


def _colour(spec: StudySpec) -> str:
    """The study's controller's palette colour (the figures' and recordings' own)."""
    return palette.color(str(getattr(spec, "controller", "") or "pi"))


def plot_indices(path: Path, indices: list[dict], spec: StudySpec) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = list(spec.metrics)
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 4.2), squeeze=False)
    for j, m in enumerate(metrics):
        ax = axes[0, j]
        rows = [r for r in indices if r["metric"] == m]
        names = [r["parameter"] for r in rows]
        if spec.method == "morris":
            xs = [r["mu_star"] for r in rows]
            ys = [r["sigma"] for r in rows]
            moved = [(n, xv, yv) for n, xv, yv in zip(names, xs, ys, strict=True)
                     if not (xv == 0 and yv == 0)]
            still = [n for n, xv, yv in zip(names, xs, ys, strict=True) if xv == 0 and yv == 0]
            ax.scatter([m_[1] for m_ in moved], [m_[2] for m_ in moved],
                       color=_colour(spec))
            seen: dict = {}
            for n, xv, yv in moved:  # names of points on the same spot stacked, not overlaid
                key = (round(float(xv), 12), round(float(yv), 12))
                seen[key] = seen.get(key, -1) + 1
                ax.annotate(n, (xv, yv), fontsize=8, xytext=(4, 4 + 10 * seen[key]),
                            textcoords="offset points")
            if still:
                ax.text(0.02, 0.98, "no effect (mu* = sigma = 0): " + ", ".join(still),
                        transform=ax.transAxes, fontsize=8, va="top", color="0.3", wrap=True)
            u = unit_of(m) or "metric's unit"
            ax.set_xlabel(f"mu*, mean |elementary effect| [{u}]")
            ax.set_ylabel(f"sigma, interaction / nonlinearity [{u}]")
            finite = [v for v in xs + ys if np.isfinite(v)]
            top = max(finite) if finite else 1.0
            ax.plot([0, top], [0, top], ":", color="0.6", lw=0.8)
        elif spec.method == "sobol":
            k = np.arange(len(rows))
            ax.bar(k - 0.2, [r["S1"] for r in rows], 0.4, yerr=[r["S1_conf"] for r in rows],
                   label="S1", capsize=3)
            ax.bar(k + 0.2, [r["ST"] for r in rows], 0.4, yerr=[r["ST_conf"] for r in rows],
                   label="ST", capsize=3)
            ax.set_xticks(k, names, rotation=20, fontsize=8)
            ax.set_xlabel("parameter")
            ax.set_ylabel("Sobol index (share of the variance) [1]")
            ax.legend(fontsize=8)
        else:
            ax.bar(names, [r["main_effect_range"] for r in rows], color="#2ca02c")
            ax.set_ylabel(f"range of the main effect [{unit_of(m) or 'metric unit'}]")
            ax.set_xlabel("parameter")
            ax.tick_params(axis="x", rotation=20, labelsize=8)
        ax.set_title(_label(m), fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{spec.method} study: {spec.trajectory}, {spec.controller} "
                 f"({Path(spec.path).name})", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def plot_grid(path: Path, spec: StudySpec, rows: list[dict], results: dict[int, dict]) -> Path:
    """Two-parameter grid: each metric against the first numeric parameter, a line per level
    of the other."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a, b = spec.names
    if isinstance(spec.parameters[a][0], str | bool):
        a, b = b, a
    y = metric_matrix(spec, rows, results)
    fig, axes = plt.subplots(1, len(spec.metrics), figsize=(5.2 * len(spec.metrics), 5.0),
                             squeeze=False)
    numeric = all(isinstance(r[b], int | float) and not isinstance(r[b], bool) for r in rows)
    levels = sorted({r[b] for r in rows}, key=float if numeric else str)
    base = _colour(spec)
    shades = {lev: palette.light(base, 0.6 * i / max(len(levels) - 1, 1))
              for i, lev in enumerate(levels)}
    for j, m in enumerate(spec.metrics):
        ax = axes[0, j]
        for lev in levels:
            # repeats (seeds) of a cell: their mean, the bar from the lowest to the highest
            cells: dict = {}
            for i, r in enumerate(rows):
                if r[b] == lev:
                    cells.setdefault(r[a], []).append(y[i, j])
            xa = sorted(cells)
            mean = np.array([_quiet(np.nanmean, cells[v]) for v in xa])
            shown = f"{lev:.4g}" if numeric else lev
            label = f"{b} = {shown}"
            if any(len(cells[v]) > 1 for v in xa):
                lo = mean - np.array([_quiet(np.nanmin, cells[v]) for v in xa])
                hi = np.array([_quiet(np.nanmax, cells[v]) for v in xa]) - mean
                n = max(len(cells[v]) for v in xa)
                ax.errorbar(xa, mean, yerr=[lo, hi], fmt="o-", ms=4, capsize=3,
                            color=shades[lev], label=f"{label} (mean, min-max of {n} seeds)")
            else:
                ax.plot(xa, mean, "o-", ms=4, color=shades[lev], label=label)
        if m == "rm_max_pole_magnitude":
            ax.axhline(1.0, color="0.4", ls=":", lw=0.8,
                       label="|z| = 1: the stability limit (above: unstable)")
        ax.set_xlabel(_label(a))
        ax.set_ylabel(_label(m))
        ax.set_title(_label(m), fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.18), frameon=False)
    fig.suptitle(f"grid study: {spec.trajectory}, {spec.controller} ({Path(spec.path).name})",
                 fontsize=11)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path
