"""The study spec: a TOML file parsed and checked into a :class:`StudySpec`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from microlathe_sim import controller_spec
from microlathe_sim.errors import MicrolatheError, decode_text
from microlathe_sim.experiments.trajectories import TRAJECTORIES
from microlathe_sim.files import input_file
from microlathe_sim.parameters import MAX_STEPS
from microlathe_sim.settings import REGISTRY, USER_PREFIX, lookup

METHODS = ("morris", "sobol", "oat", "grid")
AXIS_METRICS = (
    "max_abs_error_um", "rms_error_um", "final_error_um", "measured_max_abs_error_um",
    "measured_rms_error_um", "measured_final_error_um", "steady_state_error_um",
    "steady_state_max_abs_error_um", "oscillation_pp_um", "overshoot_um", "overshoot_pct",
    "tracking_max_abs_error_um",
)
RUN_METRICS = ("radial_error_max_um", "radial_error_rms_um", "measured_radial_error_max_um",
               "measured_radial_error_rms_um", "last_period_radial_error_max_um")
PERIOD_METRICS = ("last_period_rms_error_um", "last_period_max_abs_error_um",
                  "last_period_radial_error_max_um")
"""Figures of the run's last period: periodic trajectories, at least one period long."""
RAMP_METRICS = ("ramp_max_abs_error_um", "measured_ramp_max_abs_error_um",
                "measured_ramp_max_abs_error_counts")
"""Along the ramps (after 0.1 s, the reversals' windows left out): moving references."""
REVERSAL_METRICS = ("reversal_max_abs_error_um", "measured_reversal_max_abs_error_um",
                    "measured_reversal_max_abs_error_counts")
"""At the reversals (+-0.1 s): references that turn back (the linear test)."""
EXTRA_METRICS = ("rm_max_pole_magnitude",)
CRASH_ENV = "MICROLATHE_STUDY_CRASH_SAMPLE"
MAX_SAMPLES = 100_000
"""The largest study: 1e5 samples of the 1.5 s step take days on two cores; split larger ones."""
MAX_SAMPLE_DURATION_S = 600.0
"""A sample's simulated time at most, as the commands' --max-duration default."""


def sample_count(method: str, samples: int, levels_per_parameter: list[int]) -> int:
    """How many samples a spec asks for (SALib's Morris r (k + 1), Saltelli N (2k + 2))."""
    k = len(levels_per_parameter)
    if method == "morris":
        return samples * (k + 1)
    if method == "sobol":
        return samples * (2 * k + 2)
    if method == "grid":
        return math.prod(levels_per_parameter)
    return 1 + sum(levels_per_parameter)  # oat: the centre, then each parameter's levels
"""Fault injection for tests: a worker evaluating this sample index exits abruptly."""


@dataclass(frozen=True)
class StudySpec:
    method: str
    samples: int
    seed: int
    trajectory: str
    controller: str
    duration_s: float
    metrics: tuple[str, ...]
    parameters: dict  # name -> (low, high) or tuple of choices (grid)
    settings: dict = field(default_factory=dict)
    axis: str = "x"
    num_levels: int = 4
    text: str = ""
    path: str = ""

    @property
    def names(self) -> list[str]:
        return list(self.parameters)

    def problem(self) -> dict:
        return {"num_vars": len(self.parameters), "names": self.names,
                "bounds": [list(self.parameters[n]) for n in self.names]}

    def digest(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    def for_worker(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("text")
        return d


def _line_of(text: str, key: str) -> int | None:
    pat = re.compile(r'^\s*(?:"' + re.escape(key) + r'"|' + re.escape(key) + r")\s*=")
    for i, line in enumerate(text.splitlines(), 1):
        if pat.match(line):
            return i
    return None


def load_spec(path: str | Path) -> StudySpec:
    """Read and check a spec; every error names the file, the line and the key."""
    p = input_file(path, "study spec")
    with open(p, "rb") as f:
        data = f.read(MAX_SPEC_BYTES + 1)
    if len(data) > MAX_SPEC_BYTES:
        raise MicrolatheError(f"study spec {p}: more than {MAX_SPEC_BYTES:,} bytes, more than a "
                              "spec holds")
    text = decode_text(data, str(p))
    return parse_spec(text, str(p))


MAX_SPEC_BYTES = 1_000_000
"""The largest spec file read (the largest sensible one, a hundred parameters, is some 10 kB)."""
MAX_INTEGER = 2**63 - 1
"""The largest integer a spec may give (seeds, samples, levels: SALib's are 32 and 64 bit)."""
MAX_LEVELS = 100
"""Morris's num_levels at most (its grid has num_levels points per parameter; 4 to 10 is
usual)."""


def read_toml(text: str, where: str) -> dict:
    """``text`` parsed as TOML, every failure one error naming ``where``: malformed TOML,
    nesting too deep for the parser, an integer of more digits than Python converts, or one
    beyond 64 bits anywhere in the document."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise MicrolatheError(f"{where}: malformed TOML: {err}") from None
    except RecursionError:
        raise MicrolatheError(f"{where}: arrays or tables nested too deeply") from None
    except ValueError as err:  # an integer of more than 4300 digits
        raise MicrolatheError(f"{where}: a number too long ({' '.join(str(err).split())[:80]})"
                              ) from None
    stack = [raw]
    while stack:
        item = stack.pop()
        values = item.values() if isinstance(item, dict) else item
        for v in values:
            if isinstance(v, dict | list):
                stack.append(v)
            elif isinstance(v, int) and not isinstance(v, bool) and abs(v) > MAX_INTEGER:
                raise MicrolatheError(f"{where}: an integer beyond 64 bits "
                                      f"({str(v)[:20]}..., {len(str(abs(v)))} digits)")
    return raw


def parse_spec(text: str, where: str = "spec") -> StudySpec:
    if len(text) > MAX_SPEC_BYTES:
        raise MicrolatheError(f"{where}: {len(text):,} characters, more than a spec holds "
                              f"({MAX_SPEC_BYTES:,})")
    raw = read_toml(text, where)

    def fail(key: str, message: str):
        line = _line_of(text, key)
        at = f"{where}:{line}" if line else where
        raise MicrolatheError(f"{at}: {key}: {message}")

    known = {"method", "samples", "seed", "trajectory", "controller", "duration_s", "metrics",
             "parameters", "settings", "axis", "num_levels"}
    for key in raw:
        if key not in known:
            fail(key, f"unknown key (known: {', '.join(sorted(known))})")
    for key in ("method", "samples", "trajectory", "controller", "duration_s", "metrics",
                "parameters"):
        if key not in raw:
            raise MicrolatheError(f"{where}: missing key '{key}'")
    method = raw["method"]
    if method not in METHODS:
        fail("method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    samples = raw["samples"]
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        fail("samples", f"must be a positive integer, got {samples!r}")
    if method == "sobol" and samples & (samples - 1):
        fail("samples", f"Sobol base samples must be a power of 2, got {samples}")
    if method in ("oat", "grid") and samples < 2:
        fail("samples", f"{method} needs at least 2 levels, got {samples}")
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**32:
        fail("seed", f"must be an integer from 0 to 2**32 - 1, got {seed!r}")
    if raw["trajectory"] not in TRAJECTORIES:
        fail("trajectory", f"must be one of {', '.join(TRAJECTORIES)}, "
                           f"got {raw['trajectory']!r}")
    ctl = raw["controller"]
    try:
        ctl_spec = controller_spec.parse(ctl)
    except MicrolatheError:
        fail("controller", f"must be one of {', '.join(controller_spec.trajectory_names())} or "
                           f"module:Name (your own class), got {ctl!r}")
    dur = raw["duration_s"]
    if isinstance(dur, bool) or not isinstance(dur, int | float) or not dur > 0 \
            or not math.isfinite(dur):
        fail("duration_s", f"must be a positive number, got {dur!r}")
    if dur > MAX_SAMPLE_DURATION_S:
        fail("duration_s", f"must be at most {MAX_SAMPLE_DURATION_S:g} s per sample, got {dur:g}")
    axis = raw.get("axis", "x")
    if axis not in ("x", "z"):
        fail("axis", f"must be x or z, got {axis!r}")
    levels = raw.get("num_levels", 4)
    if not isinstance(levels, int) or isinstance(levels, bool) or levels < 2 or levels % 2 \
            or levels > MAX_LEVELS:
        fail("num_levels", f"must be an even integer from 2 to {MAX_LEVELS}, got {levels!r}")
    metrics = raw["metrics"]
    if not isinstance(metrics, list) or not metrics or \
            not all(isinstance(m, str) for m in metrics):
        fail("metrics", "must be a non-empty list of metric names")
    traj = TRAJECTORIES[raw["trajectory"]]
    allowed = AXIS_METRICS + EXTRA_METRICS + (PERIOD_METRICS[:2] if traj.period_s else ()) + (
        RUN_METRICS if raw["trajectory"] == "circle" else ()) + (
        RAMP_METRICS if traj.ramps else ()) + (REVERSAL_METRICS if traj.reversals_s else ())
    for m in metrics:
        if m not in allowed:
            fail("metrics", f"unknown metric '{m}' for the {raw['trajectory']} trajectory "
                            f"(known: {', '.join(allowed)})")
    if traj.period_s and any(m in PERIOD_METRICS for m in metrics) and \
            isinstance(raw["duration_s"], (int, float)) and raw["duration_s"] < traj.period_s:
        fail("duration_s", f"the last-period metrics need at least one period of the "
                           f"{raw['trajectory']} ({traj.period_s:g} s), got {raw['duration_s']}")
    if "rm_max_pole_magnitude" in metrics and raw["controller"] != "rm":
        fail("metrics", "rm_max_pole_magnitude needs controller = \"rm\"")
    params = raw["parameters"]
    if not isinstance(params, dict) or not params:
        fail("parameters", "must be a table with at least one parameter")
    parsed = {}
    for name, bounds in params.items():
        if name not in REGISTRY:
            fail(name, f"unknown parameter (known: {', '.join(sorted(REGISTRY))})")
        reg = REGISTRY[name]
        choices = (isinstance(bounds, list) and bounds and
                   all(isinstance(b, str | bool) for b in bounds))
        if choices:
            if method != "grid":
                fail(name, "a list of choices is only allowed with method = \"grid\"")
            for b in bounds:
                try:
                    reg.parse(b)
                except MicrolatheError as err:
                    fail(name, str(err))
            parsed[name] = tuple(bounds)
            continue
        if reg.kind not in ("float", "optional_float", "int"):
            fail(name, f"is a {reg.kind} setting: give a list of choices (grid) or put it "
                       "in [settings]")
        if not (isinstance(bounds, list) and len(bounds) == 2 and
                all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)):
            fail(name, f"bounds must be [low, high], got {bounds!r}")
        lo, hi = float(bounds[0]), float(bounds[1])
        if not lo < hi:
            fail(name, f"low bound {lo:g} must be below high bound {hi:g}")
        for b in (lo, hi):
            try:
                reg.check_bound(b, name)
            except MicrolatheError as err:
                fail(name, f"bound {b:g} is outside physical sense: {err}")
        parsed[name] = (lo, hi)
    levels_each = [len(b) if isinstance(b[0], str | bool) else samples for b in parsed.values()]
    count = sample_count(method, samples, levels_each)
    if count > MAX_SAMPLES:
        fail("samples", f"the spec asks for {count:,} samples, more than the limit of "
                        f"{MAX_SAMPLES:,}: lower samples or the number of parameters, or split "
                        "the study")
    settings = raw.get("settings", {})
    if not isinstance(settings, dict):
        fail("settings", "must be a table")
    fixed = {}
    for name, value in settings.items():
        user_arg = name.startswith(USER_PREFIX) and ctl_spec.user is not None
        if name not in REGISTRY and not user_arg:
            fail(name, f"unknown parameter (known: {', '.join(sorted(REGISTRY))}, or "
                       f"{USER_PREFIX}KEY for a module:Name controller)")
        if name in parsed:
            fail(name, "is both sampled and fixed")
        try:
            fixed[name] = lookup(name).parse(value)
        except MicrolatheError as err:
            fail(name, str(err))
    spec = StudySpec(method=method, samples=samples, seed=seed, trajectory=raw["trajectory"],
                     controller=raw["controller"], duration_s=float(dur),
                     metrics=tuple(metrics), parameters=parsed, settings=fixed, axis=axis,
                     num_levels=levels, text=text, path=where)
    check_as_run(spec, ctl_spec, fail)
    return spec


def levels_of(spec: StudySpec, name: str) -> list:
    """The values a spec's parameter takes in its samples, as far as a check needs them: its
    choices; a numeric one's grid or one-at-a-time levels (whole numbers for an integer
    setting); its bounds for Morris and Sobol."""
    import numpy as np

    b = spec.parameters[name]
    if isinstance(b[0], str | bool):
        return list(b)
    if spec.method in ("morris", "sobol"):
        return [b[0], b[1]]
    values = np.linspace(b[0], b[1], min(spec.samples, MAX_SAMPLES))
    if REGISTRY[name].kind == "int":
        return sorted({float(v) for v in np.round(values)})
    return [float(values[0]), float(values[-1])]  # the range check is monotone: the ends


def check_as_run(spec: StudySpec, ctl_spec, fail) -> None:
    """A spec's run refused as ``microlathe run`` would refuse it, before any sample: a
    learning controller on a trajectory without a period, a setting of another controller's
    family, a fractional value of an integer setting, a value of a parameter outside its
    choices or a combination the settings refuse (each value of each parameter, with the
    fixed settings), a duration under one servo period, more physics steps than a command
    may take."""
    from microlathe_sim.settings import CONTROLLER_TARGETS, Settings

    traj = TRAJECTORIES[spec.trajectory]
    if ctl_spec.learns and traj.period_s is None:
        fail("controller", f"{spec.controller} learns over the periods of a periodic "
                           f"reference; the {spec.trajectory} has none (use sine or circle)")
    for name in [*spec.parameters, *spec.settings]:
        target = lookup(name).target
        if target in CONTROLLER_TARGETS and target not in ctl_spec.families:
            fail(name, f"applies to the {target} controllers, not to controller = "
                       f"\"{spec.controller}\"")
        if name in spec.parameters and REGISTRY[name].kind == "int" and \
                spec.method in ("morris", "sobol") and \
                not isinstance(spec.parameters[name][0], str | bool):
            fail(name, f"is a whole number: {spec.method} samples fractions of its range; "
                       "sample it with method = \"grid\" or \"oat\"")
    levels = {n: levels_of(spec, n) for n in spec.parameters}
    base = {**spec.settings, **{n: v[0] for n, v in levels.items()}}
    periods, steps = [], []
    for name, values in levels.items():
        for value in values:
            try:
                settings = Settings.from_values({**base, name: value}, where="")
            except MicrolatheError as err:
                fail(name, f"the value {value!r} is refused as a run would refuse it: {err}")
            periods.append(settings.run.servo_period_s)
            steps.append(settings.machine)
    period = max(periods)
    if spec.duration_s < period:
        fail("duration_s", f"must be at least one servo period ({period:g} s), got "
                           f"{spec.duration_s:g}")
    dts = [m.timestep_s for m in steps if m.timestep_s is not None]
    if dts and spec.duration_s / min(dts) > MAX_STEPS:
        fail("duration_s", f"{spec.duration_s:g} s at the timestep {min(dts):g} s is "
                           f"{spec.duration_s / min(dts):.3g} physics steps a sample, more "
                           f"than {MAX_STEPS:.0e}")


def check_steps(spec: StudySpec, model_timestep_s: float) -> None:
    """Refuse a spec whose samples take more physics steps than a command may, at the model's
    own timestep (the samples that set none, or a sim.preset, run at it)."""
    if spec.duration_s / model_timestep_s > MAX_STEPS:
        raise MicrolatheError(f"{spec.path}: duration_s {spec.duration_s:g} s at the model's "
                              f"timestep {model_timestep_s:g} s is "
                              f"{spec.duration_s / model_timestep_s:.3g} physics steps a "
                              f"sample, more than {MAX_STEPS:.0e}")
