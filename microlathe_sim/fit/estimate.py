"""The staged fit of registry parameters to encoder logs, its uncertainty and its validation.

Built on ``scipy.optimize.least_squares`` (trust-region reflective, the registry's physical
ranges as bounds), not on ``mujoco.sysid``: sysid rolls a plain ``MjModel`` out from a control
sequence, while a rollout here is the servo loop's drive planning, clamp switching and PZT
hysteresis in Python between physics phases, and its optional dependencies are not installed
(``mujoco.sysid`` imports empty). The statistics are those sysid reports (a Jacobian at the
optimum, a covariance, intervals, correlations), with intervals that respect autocorrelated
residuals (below).

The stages, each a least-squares problem over a subset with the others held:

1. latency, from the split of a move over the next two encoder increments
   (:func:`~microlathe_sim.fit.excitation.lag_split`), no rollout;
2. gain and swing (``drive.command_gain_um``, ``pzt.stroke_um``), the large moves' scale;
3. the small moves' and reversals' parameters (friction, pre-sliding, hysteresis);
4. a joint refinement of every identified parameter, from where the stages left them.

The Jacobian is forward differences, its rollouts (one per parameter and log) run at once on
the studies' process pool, a few to a worker call on one ``mujoco.batch.Batch``
(:func:`~microlathe_sim.fit.replay.rollout_many`), so that a 6-parameter Jacobian costs about
6 / workers runs.

Uncertainty: the residual is the simulated slide position minus the logged encoder, whose
noise is at least the quantisation ``q / sqrt(12)`` (18 nm at the 62.5 nm count) plus the
logged noise. The residual of a position is autocorrelated, so J'J intervals (``sigma^2
(J'J)^-1``, independent errors) are too narrow; the interval reported is the wider of those and
a moving-block bootstrap of the residuals through the linearised fit (``dtheta* = J^+ e*``,
blocks as long as the residuals' autocorrelation), widened in quadrature by the residual's
grain: the residual is not differentiable below the scale at which one cycle's breakaway flips,
so the fit resolves a parameter only to its finite-difference step (the secant the Jacobian
is), which enters as one more standard deviation; at 95 %.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.fit.replay import Replay, rollouts
from microlathe_sim.parameters import REGISTRY

STAGES = (("large moves", ("drive.command_gain_um", "pzt.stroke_um")),
          ("small moves and reversals", ("guide.friction", "guide.preload_n",
                                         "pzt.stiffness_n_per_m", "guide.presliding_um",
                                         "pzt.hysteresis_ratio")))
FD_STEP = {"drive.command_latency_s": 2.5e-5}
"""Absolute finite-difference steps (the latency: 10 timesteps, well above its 2.5 us grain);
every other parameter steps 1 % of its value."""

BOOTSTRAP_REPLICATES = 2000
Z95 = 1.959964


def fit_bounds(name: str) -> tuple[float, float]:
    """The registry's physical range as the fit's bounds (an open lower end just inside; the
    pre-sliding kept above 0, whose rigid contact is another model)."""
    p = REGISTRY[name]
    lo = 0.0 if p.lower is None else float(p.lower)
    if p.lower_open or name == "guide.presliding_um":
        lo = lo + max(abs(lo), 1.0) * 1e-4
    return lo, float(p.upper)


@dataclass
class Problem:
    """Logs to fit, on a pool: the residual of any set of registry values."""

    replays: Sequence[Replay]
    fixed: Mapping[str, float]
    pool: object
    model: str | None = None
    evaluations: int = 0
    runs: int = 0

    def measured(self) -> np.ndarray:
        return np.concatenate([np.diff(r.measured_um[a]) for r in self.replays
                               for a in r.measured_um])

    def simulate(self, candidates: Sequence[Mapping[str, float]]) -> list[list[dict]]:
        """Every candidate's rollout of every log (all at once on the pool)."""
        jobs = [({**self.fixed, **c}, r) for c in candidates for r in self.replays]
        got = rollouts(self.pool, self.model, jobs)
        self.evaluations += len(candidates)
        self.runs += len(jobs)
        n = len(self.replays)
        return [got[i * n:(i + 1) * n] for i in range(len(candidates))]

    def residuals(self, candidates: Sequence[Mapping[str, float]]) -> list[np.ndarray]:
        y = self.measured()
        out = []
        for sims in self.simulate(candidates):
            s = np.concatenate([np.diff(sim[a]) for r, sim in zip(self.replays, sims,
                                                                   strict=True)
                                for a in r.measured_um])
            out.append(s - y)
        return out


@dataclass
class StageResult:
    name: str
    params: list[str]
    values: dict[str, float]
    cost_before: float
    cost_after: float
    status: int
    evaluations: int
    message: str

    @property
    def converged(self) -> bool:
        return self.status > 0


def least_squares_stage(problem: Problem, name: str, free: Sequence[str],
                        values: Mapping[str, float], max_evaluations: int) -> tuple[StageResult,
                                                                                    np.ndarray,
                                                                                    np.ndarray]:
    """Fit ``free`` with the other ``values`` held: (result, residual, Jacobian) at the end,
    the Jacobian in the parameters' own units."""
    from scipy.optimize import least_squares

    free = list(free)
    held = {k: v for k, v in values.items() if k not in free}
    scale = np.array([abs(values[n]) or (fit_bounds(n)[1] - fit_bounds(n)[0]) * 0.1
                      for n in free])
    lo = np.array([fit_bounds(n)[0] for n in free]) / scale
    hi = np.array([fit_bounds(n)[1] for n in free]) / scale
    cache: dict[tuple, np.ndarray] = {}

    def theta(z):
        return {**held, **{n: float(v) for n, v in zip(free, z * scale, strict=True)}}

    def fun(z):
        key = tuple(np.round(z, 12))
        if key not in cache:
            cache[key] = problem.residuals([theta(z)])[0]
        return cache[key]

    def jac(z):
        r0 = fun(z)
        steps = _steps(free, z * scale, lo * scale, hi * scale)
        trial = []
        for i, h in enumerate(steps):
            zi = z.copy()
            zi[i] += h / scale[i]
            trial.append(theta(zi))
        cols = [(r - r0) / (h / scale[i])
                for i, (r, h) in enumerate(zip(problem.residuals(trial), steps, strict=True))]
        return np.column_stack(cols)

    z0 = np.clip(np.array([values[n] for n in free]) / scale, lo, hi)
    before = float(0.5 * np.sum(fun(z0) ** 2))
    res = least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                        max_nfev=max_evaluations, xtol=1e-6, ftol=1e-8, gtol=1e-8)
    out = theta(res.x)
    r = fun(res.x)
    j_units = jac(res.x) / scale  # d r / d theta
    return (StageResult(name, free, {n: out[n] for n in free}, before,
                        float(0.5 * np.sum(r ** 2)), int(res.status), int(res.nfev),
                        str(res.message)), r, j_units)


GRID_POINTS, GRID_LEVELS = 6, 2
"""A stage's search per parameter: ``GRID_POINTS`` values across a bracket, rolled out at once,
the bracket then narrowed around the best, ``GRID_LEVELS`` times. The residual is not smooth
in friction or pre-sliding (a cycle breaks away or does not), so a stage searches before the
joint refinement's Gauss-Newton steps."""

STAGE_PASSES = (1.0,)
"""The stages' passes, each the bracket's scale (one pass: a second, narrower one moved no fit
of the tests out of its local minimum)."""

JOINT_NARROW = 0.1
"""The joint refinement's coordinate sweep searches a tenth of a stage's first bracket (each
parameter again, the others now near their values), before its Gauss-Newton steps."""

BRACKET = {"drive.command_latency_s": 4e-4}
"""Half-width of a stage's first bracket (absolute); every other parameter: 30 % of its value."""


def grid_stage(problem: Problem, name: str, free: Sequence[str],
               values: Mapping[str, float], narrow: float = 1.0,
               levels: int = GRID_LEVELS) -> StageResult:
    """Coordinate search of ``free`` (one after the other, :data:`GRID_POINTS` values a level,
    all of a level rolled out at once), the other ``values`` held."""
    current = dict(values)
    cost0 = best = float(0.5 * np.sum(problem.residuals([current])[0] ** 2))
    evaluations = 1
    for n in free:
        lo, hi = fit_bounds(n)
        half = narrow * BRACKET.get(n, 0.3 * abs(current[n]) or 0.1 * (hi - lo))
        for _ in range(levels):
            grid = np.unique(np.clip(np.linspace(current[n] - half, current[n] + half,
                                                 GRID_POINTS), lo, hi))
            trial = [{**current, n: float(v)} for v in grid]
            costs = [float(0.5 * np.sum(r ** 2)) for r in problem.residuals(trial)]
            evaluations += len(trial)
            i = int(np.argmin(costs))
            if costs[i] < best:
                best, current = costs[i], trial[i]
            half = 1.5 * (grid[-1] - grid[0]) / max(GRID_POINTS - 1, 1) / 2
    return StageResult(name, list(free), {n: current[n] for n in free}, cost0, best, 1,
                       evaluations, "coordinate search")


def _steps(names, x, lo, hi) -> list[float]:
    steps = []
    for n, v, a, b in zip(names, x, lo, hi, strict=True):
        h = FD_STEP.get(n, 0.01 * abs(v) or 1e-3 * (b - a))
        steps.append(h if v + h <= b else -h)
    return steps


@dataclass
class Uncertainty:
    sigma_um: float
    sigma_floor_um: float
    block: int
    sd_jtj: dict[str, float]
    sd_bootstrap: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    correlation: list[list[float]]
    seed: int


def residual_block(r: np.ndarray) -> int:
    """The moving block's length: the first lag where the residuals' autocorrelation falls
    inside its 95 % band for white noise (2 / sqrt(n)), at most a fifth of the record."""
    n = r.size
    x = r - r.mean()
    var = float(np.dot(x, x))
    if var == 0 or n < 10:
        return 1
    limit = max(1, n // 5)
    for lag in range(1, limit + 1):
        if abs(float(np.dot(x[:-lag], x[lag:])) / var) < 2 / math.sqrt(n):
            return lag
    return limit


def uncertainty(names: Sequence[str], values: Mapping[str, float], r: np.ndarray,
                j: np.ndarray, *, floor_um: float, seed: int = 0) -> Uncertainty:
    """J'J and moving-block-bootstrap standard deviations, 95 % intervals (the wider of the
    two, clipped to the physical range), the correlation matrix."""
    n, p = j.shape
    sigma = max(math.sqrt(float(np.sum(r ** 2)) / max(n - p, 1)), floor_um)
    jp = np.linalg.pinv(j)
    cov_jtj = sigma ** 2 * (jp @ jp.T)
    block = residual_block(r)
    rng = np.random.default_rng(seed)
    starts = rng.integers(0, n, size=(BOOTSTRAP_REPLICATES, -(-n // block)))
    idx = (starts[:, :, None] + np.arange(block)[None, None, :]).reshape(
        BOOTSTRAP_REPLICATES, -1)[:, :n] % n
    resid = r - r.mean()
    e = resid[idx]
    e *= max(floor_um / max(float(np.std(resid)), 1e-30), 1.0)  # never below the encoder
    draws = e @ jp.T  # (B, p)
    cov_boot = np.cov(draws, rowvar=False).reshape(p, p)
    sd_j = np.sqrt(np.maximum(np.diag(cov_jtj), 0))
    sd_b = np.sqrt(np.maximum(np.diag(cov_boot), 0))
    grain = np.abs(np.array(_steps(names, np.array([values[n] for n in names]),
                                   *np.array([fit_bounds(n) for n in names]).T)))
    sd = np.sqrt(np.maximum(sd_j, sd_b) ** 2 + grain ** 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_boot / np.outer(sd_b, sd_b)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    intervals = {}
    for i, name in enumerate(names):
        lo, hi = fit_bounds(name)
        v = values[name]
        intervals[name] = (max(v - Z95 * sd[i], lo), min(v + Z95 * sd[i], hi))
    return Uncertainty(sigma, floor_um, block, dict(zip(names, map(float, sd_j), strict=True)),
                       dict(zip(names, map(float, sd_b), strict=True)), intervals,
                       corr.round(6).tolist(), seed)


def metrics(measured: np.ndarray, simulated: np.ndarray, command: np.ndarray | None,
            window: int = 5) -> dict:
    """NRMSE fit [%] (100 (1 - |y - s| / |y - mean y|)), the largest error [um], and the
    reversal peak: the largest error within ``window`` samples after a command reversal."""
    err = simulated - measured
    spread = float(np.linalg.norm(measured - measured.mean()))
    fit = 100.0 * (1.0 - float(np.linalg.norm(err)) / spread) if spread > 0 else float("nan")
    peak = float("nan")
    if command is not None:
        u = np.asarray(command, dtype=float)
        moving = np.flatnonzero(np.abs(u) > 0)
        sign = np.sign(u[moving])
        rev = moving[1:][sign[1:] != sign[:-1]]
        if rev.size:
            peak = max(float(np.max(np.abs(err[k:k + window + 1]))) for k in rev)
    return {"nrmse_fit_pct": fit, "max_error_um": float(np.max(np.abs(err))),
            "reversal_peak_um": peak}


def validation_rows(problem: Problem, replays: Sequence[Replay],
                    before: Mapping[str, float], after: Mapping[str, float]) -> list[dict]:
    """Per log and axis, :func:`metrics` before and after the fit (both rolled out at once)."""
    sub = Problem(replays, problem.fixed, problem.pool, problem.model)
    sims = sub.simulate([before, after])
    rows = []
    for i, r in enumerate(replays):
        for a in r.measured_um:
            rows.append({"log": r.name, "axis": a,
                         "before": metrics(r.measured_um[a], sims[0][i][a], r.commands.get(a)),
                         "after": metrics(r.measured_um[a], sims[1][i][a], r.commands.get(a))})
    problem.runs += sub.runs
    return rows


@dataclass
class FitResult:
    names: list[str]
    start: dict[str, float]
    values: dict[str, float]
    stages: list[StageResult]
    converged: bool
    uncertainty: Uncertainty | None
    residual_um: np.ndarray
    runs: int
    latency_split: dict = field(default_factory=dict)


def staged_fit(problem: Problem, names: Sequence[str], start: Mapping[str, float],
               excitation: Mapping, *, max_evaluations: int = 20, floor_um: float,
               seed: int = 0, progress: Callable[[str], None] | None = None) -> FitResult:
    """The stages of the module docstring over the identified ``names``."""
    values = dict(start)
    stages: list[StageResult] = []
    split = {}
    if "drive.command_latency_s" in names and excitation.get("latency_from_split_s") is not None:
        lat = float(np.clip(excitation["latency_from_split_s"],
                            *fit_bounds("drive.command_latency_s")))
        split = {"fraction": excitation["lag_fraction"], "latency_s": lat}
        values["drive.command_latency_s"] = lat
    for sweep_no, narrow in enumerate(STAGE_PASSES):
        for stage, members in STAGES:
            free = [n for n in members if n in names]
            if stage == "large moves" and "drive.command_latency_s" in names:
                free.insert(0, "drive.command_latency_s")
            if not free:
                continue
            label = stage if sweep_no == 0 else f"{stage}, again"
            if progress:
                progress(f"stage {label}: {', '.join(free)}")
            res = grid_stage(problem, label, free, values, narrow=narrow)
            values.update(res.values)
            stages.append(res)
    if progress and names:
        progress(f"joint refinement: {', '.join(names)}")
    if names:
        sweep = grid_stage(problem, "joint sweep", names, values, narrow=JOINT_NARROW,
                           levels=1)
        values.update(sweep.values)
        stages.append(sweep)
    if not names:  # nothing identified: nothing fitted
        return FitResult([], dict(start), values, stages, True, None, np.zeros(0),
                         problem.runs, split)
    res, r, j = least_squares_stage(problem, "joint", names, values, max_evaluations)
    values.update(res.values)
    stages.append(res)
    unc = uncertainty(names, values, r, j, floor_um=floor_um, seed=seed)
    return FitResult(list(names), dict(start), values, stages, res.converged, unc, r,
                     problem.runs, split)


def check_names(items: Sequence[str]) -> dict[str, float | None]:
    """``--params NAME[=START],...`` checked against the registry and the fittable set."""
    from microlathe_sim.fit.excitation import FITTABLE
    from microlathe_sim.parameters import lookup

    out: dict[str, float | None] = {}
    for item in items:
        name, _, start = (s.strip() for s in item.partition("="))
        if not name:
            continue
        p = lookup(name, "--params: ")
        if name not in FITTABLE:
            raise MicrolatheError(f"--params {name} is not seen in an encoder log (fittable: "
                                  f"{', '.join(FITTABLE)})")
        if name in out:
            raise MicrolatheError(f"--params {name} is given twice")
        out[name] = float(p.parse(start, "--params ")) if start else None
    if not out:
        raise MicrolatheError("--params names no parameter")
    return out
