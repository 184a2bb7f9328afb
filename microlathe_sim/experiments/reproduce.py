"""``microlathe reproduce``: the paper's experiment redone on the simulated machine.

1. Identification (as the paper did): each axis, open loop, is driven by a PRBS on the command
   (maximum-length, order 7, each bit held 2 servo periods, amplitude +/- 0.8: a move of 0.8
   times the model's calibrated ``drive_command_gain_um`` a cycle, inside the drive's step
   range) for 2 s; eq. 10's alpha1, alpha2 are fitted by least squares to the encoder readings
   (``controllers.identification.fit_eq10``). The agreement with the paper's alpha1 and alpha2
   is calibrated, not predicted: the stroke to the paper's feed, the gain to alpha2 and the
   latency to alpha1 (``CALIBRATED``; model/README.md), which the summary and REPORT.md say.
2. Design from the identified models: PI by the symmetric optimum (``controllers.pi``); RM with
   the paper's discretisation (eq. 12) at the paper's wn = 320 and at the best wn of a scan
   (score: mean of the tracking max-abs errors of the linear and sine tests on x); also RM
   discretised by Tustin at wn = 320, to separate the control law from its discretisation.
3. PI and the RMs on the four trajectories; metrics on the true position.

Independent simulations run in parallel worker processes that receive the model XML, a few
to a worker call, stepped together on one ``mujoco.batch.Batch`` (``run_trajectories``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from controllers import closed_loop
from controllers.identification import fit_eq10, prbs
from controllers.pi import symmetric_optimum
from controllers.reference_model import ReferenceModel
from microlathe_sim.experiments.closed_loop import run_trajectories
from microlathe_sim.experiments.parallel import (
    Jobs,
    Progress,
    TaskPool,
    default_workers,
    worker_machine,
)
from microlathe_sim.machine import AXES, Machine
from microlathe_sim.servo import RunConfig, ServoLoop

PAPER_ALPHA1, PAPER_ALPHA2, PAPER_OMEGA_N = 6.67e-6, 0.0033, 320.0
PAPER = {
    "linear": {"pi_max_error_um": 0.9, "rm_max_error_um_below": 0.5},
    "sine": {"rm_max_error_um_below": 0.5},
    "step": {"pi_steady_state_error_um": 0.3, "rm_steady_state_error_um_below": 0.1,
             "rm_oscillates_more": True},
    "circle": {"rm_fits_better": True},
}
CALIBRATED = {
    "pzt_stroke_m": "the full step's feed to the paper's 0.4 mm/s at 200 Hz",
    "drive_command_gain_um": "identified alpha2 to the paper's 0.0033 (x axis)",
    "drive_command_gain_z_um": "identified alpha2 to the paper's 0.0033 (z axis)",
    "drive_command_latency_s": "identified alpha1 to the paper's 6.67e-6 (x axis; one "
                               "latency for both axes: one servo computer)",
}
"""The machine's values calibrated to the paper's own numbers (model/README.md gives the
procedure): what they were fitted to."""
TRAJECTORY_ORDER = ("linear", "sine", "step", "circle")
DEFAULT_SEEDS = 3
"""Closed-loop runs per test and controller: the nominal one and ``seeds - 1`` variants."""
SEED_NOISE_UM = 0.01
"""Encoder noise of the variant runs [um] (10 nm, inside ``compare --robustness``'s 0-20 nm)."""
SEED_ALPHA_SPREAD = 0.01
"""The variants design from alpha1 and alpha2 each moved by a uniform +-1 %: the spread an
identification's last digits carry (RM at wn 320 is chaotic in them)."""
CONTROLLER_LABELS = {
    "pi": "PI (symmetric optimum)",
    "rm": "RM eq. 12, wn = 320",
    "rm_best": "RM eq. 12, best wn",
    "rm_tustin": "RM Tustin, wn = 320",
}


def distinct_controllers(summary: dict) -> list[str]:
    """The controllers of a reproduce run that are distinct runs: ``rm_best`` is left out when
    the scan's best wn is the paper's (it is then the same run as ``rm``, drawn once)."""
    best = summary["design"]["rm"]["omega_n_best"]
    return [c for c in CONTROLLER_LABELS if not (c == "rm_best" and best == PAPER_OMEGA_N)]


@dataclass(frozen=True)
class Plan:
    """Durations and grids of a reproduce run (``quick`` shortens everything for tests)."""

    identification_s: float
    prbs_amplitude: float
    scan_omega_n: tuple[float, ...]
    durations_s: dict
    pi_dead_zone_um: float

    @classmethod
    def full(cls) -> Plan:
        return cls(2.0, 0.8, (160.0, 200.0, 240.0, 260.0, 280.0, 300.0, 320.0, 360.0),
                   {"linear": 2.5, "sine": 2.0, "step": 1.5, "circle": 2.0}, 0.0625)

    @classmethod
    def quick(cls) -> Plan:
        return cls(1.0, 0.8, (240.0, 320.0),
                   {"linear": 1.5, "sine": 1.0, "step": 0.8, "circle": 1.0}, 0.0625)

    def simulated_s(self, seeds: int) -> float:
        """Simulated seconds the whole experiment takes at most (the best wn's runs counted
        as if it were not the paper's): what the step bound is checked against."""
        from microlathe_sim.experiments.drive_curve import RUN_S

        d = self.durations_s
        identification = 2 * len(AXES) * self.identification_s
        opened = CURVE_RUNGS * RUN_S + len(FINE_MOVES_UM) * FINE_S
        scan = len(self.scan_omega_n) * (d["linear"] + min(d["sine"], 1.0))
        runs = len(CONTROLLER_LABELS) * seeds * sum(d[t] for t in TRAJECTORY_ORDER)
        return identification + opened + scan + runs + 2 * d["sine"]


# -- tasks (module level: they run in worker processes) -----------------------------------------
def task_identify(xml: str, axis: str, duration_s: float, amplitude: float,
                  run_fields: dict | None = None) -> dict:
    machine = worker_machine(xml)
    cfg = RunConfig(duration_s=duration_s, **(run_fields or {}))
    n = int(round(duration_s / cfg.servo_period_s))
    from controllers import Playback

    u = prbs(n, amplitude=amplitude)
    result = ServoLoop(machine, cfg).run({axis: Playback(commands=u)})
    tr = result.axes[axis]
    fit = fit_eq10(tr.command[:-1], tr.measured_um[:-1], cfg.servo_period_s)
    return {"alpha1": fit.alpha1, "alpha2": fit.alpha2, "tau_s": fit.tau_s,
            "fit_ratio": fit.fit_ratio, "rms_residual_um": fit.rms_residual_um,
            "samples": fit.samples, "signal": f"PRBS order 7, hold 2, +/-{amplitude:g}, "
                                              f"{duration_s:g} s",
            "_time_s": result.time_s, "_command": tr.command, "_measured_um": tr.measured_um,
            "wall_s": result.wall_s}


def task_runs(many: list[tuple]) -> list:
    """Runs ``(xml, trajectory, controller, axis_kwargs, duration_s, trace, run_fields)``
    stepped together (``run_trajectories``), each on its own machine; a run that failed raises
    its error, as it would alone."""
    jobs = []
    for xml, trajectory, controller, axis_kwargs, duration_s, trace, run_fields in many:
        overrides = dict(run_fields or {})
        if trace:
            overrides["trace_window_s"] = (0.1, 0.12)
        jobs.append({"trajectory": trajectory, "controller": controller,
                     "duration_s": duration_s, "axis_kwargs": axis_kwargs,
                     "config_overrides": overrides, "machine": Machine.from_xml(xml)})
    out = run_trajectories(jobs, raise_errors=True)
    for ex in out:
        ex.machine = None  # the caller has the same machine; do not pickle it back
    return out


FINE_MOVES_UM = (0.05, 0.1, 0.2, 0.3)
FINE_S = 0.03
"""Each fine move's run [s]."""


CURVE_RUNGS = 12


def task_fine(xml: str, run_fields: dict | None = None, what: str = "fine"):
    """The fine-positioning dead band: from rest, one fine move d (feed PZT alone, clamp
    engaged) on x; how far the slide went, after the ringing has settled. ``what="curve"``:
    the drive's curve on x instead, :data:`CURVE_RUNGS` steady commands from 0 to the full
    move (``experiments.drive_curve.measure_moves``) and whether it is monotone."""
    from controllers import Playback

    machine = worker_machine(xml)
    if what == "curve":
        from microlathe_sim.experiments.drive_curve import measure_moves
        from microlathe_sim.machine.drive import full_move_m

        cfg = RunConfig(**(run_fields or {})).resolve(machine)
        full = full_move_m(machine.design, cfg.drive_sequence, cfg.hysteresis) * 1e6
        d, moves = measure_moves(machine, "x", cfg, ladder_um=np.linspace(
            full / CURVE_RUNGS, full, CURVE_RUNGS), add_full=False)
        return {"sequence": cfg.drive_sequence, "d_um": d.tolist(), "move_um": moves.tolist(),
                "monotone": bool(np.all(np.diff(moves) > 0)),
                "smallest_move_um": float(moves.min())}
    cfg = RunConfig(duration_s=FINE_S, **(run_fields or {}))
    gain = cfg.resolve(machine).gain_um("x")
    out = []
    for d_um in FINE_MOVES_UM:
        x = ServoLoop(machine, cfg).run({"x": Playback(commands=[d_um / gain])}).axes["x"].true_um
        out.append({"commanded_um": d_um, "moved_um": float(x[-1] - x[0]),
                    "made_fraction": float((x[-1] - x[0]) / d_um)})
    return out


# -- the whole experiment ---------------------------------------------------------------------
def _rm_kwargs(ident: dict, omega_n: float, discretization: str) -> dict:
    return {"alpha1": ident["alpha1"], "alpha2": ident["alpha2"], "omega_n": omega_n,
            "discretization": discretization}


def _pi_kwargs(ident: dict, dead_zone_um: float) -> dict:
    g = symmetric_optimum(alpha1=ident["alpha1"], alpha2=ident["alpha2"], period_s=0.005)
    return {"kp": g["kp"], "ki": g["ki"], "dead_zone_um": dead_zone_um}


def _stability(ident: dict, omega_n: float, discretization: str) -> float:
    rm = ReferenceModel(warn=False, **_rm_kwargs(ident, omega_n, discretization))
    return float(closed_loop(rm, alpha1=ident["alpha1"], alpha2=ident["alpha2"])
                 .max_pole_magnitude)


def operating_point_command(machine: Machine, run_fields: dict | None = None,
                            axis: str = "x") -> float:
    """The PRBS amplitude of the identification at the tests' operating point: the command of
    the linear test's move per servo period (100 um/s x 5 ms = 0.5 um) with the machine's
    command gain. The paper's identification signal (+-0.8) moves 0.8 x the gain a cycle, a
    range the tests never visit."""
    from microlathe_sim.experiments.trajectories import LINEAR_SPEED_UM_S

    cfg = RunConfig(**(run_fields or {})).resolve(machine)
    return LINEAR_SPEED_UM_S * cfg.servo_period_s / cfg.gain_um(axis)


def seed_variant(ident: dict, seed: int, run_fields: dict) -> tuple[dict, dict]:
    """The identified models and run settings of variant ``seed``: seed 0 is the nominal run
    (the models as identified, the run's own settings); each further seed designs from alpha1
    and alpha2 moved by a uniform +-:data:`SEED_ALPHA_SPREAD` (its own draw per axis) and
    reads encoders with :data:`SEED_NOISE_UM` of noise (or the run's own noise, if set) under
    its own noise seed."""
    if seed == 0:
        return ident, dict(run_fields)
    import numpy as np

    rng = np.random.default_rng([seed, 27])
    moved = {}
    for a, i in ident.items():
        f1, f2 = 1 + rng.uniform(-SEED_ALPHA_SPREAD, SEED_ALPHA_SPREAD, 2)
        moved[a] = {**i, "alpha1": i["alpha1"] * f1, "alpha2": i["alpha2"] * f2}
    fields = {**run_fields, "seed": seed}
    fields.setdefault("encoder_noise_um", SEED_NOISE_UM)
    if not fields["encoder_noise_um"]:
        fields["encoder_noise_um"] = SEED_NOISE_UM
    return moved, fields


def _spread(metrics: list[dict]) -> tuple[dict, dict]:
    """The median of each number over the seeds' metrics, and its [min, max]."""
    import numpy as np

    med, rng = {}, {}
    for key, v0 in metrics[0].items():
        if isinstance(v0, dict):
            med[key], rng[key] = _spread([m[key] for m in metrics])
        elif isinstance(v0, int | float) and not isinstance(v0, bool):
            vals = [float(m[key]) for m in metrics]
            med[key] = float(np.median(vals))
            rng[key] = [min(vals), max(vals)]
        else:
            med[key] = v0
    return med, rng


def reproduce(*, machine: Machine | None = None, workers: int | None = None, quick: bool = False,
              progress: bool = True, trace: bool = False, run_fields: dict | None = None,
              seeds: int | None = None) -> tuple[dict, dict]:
    """Run the whole experiment; return ``(summary, data)``: the JSON-able summary and the
    arrays (identification records and Experiments) that figures and recordings need.
    ``run_fields``: run settings for every simulation (e.g. ``friction="stribeck"``).
    ``seeds``: closed-loop runs per test and controller (:func:`seed_variant`; default
    :data:`DEFAULT_SEEDS`, 1 with ``quick``); each run's ``axes`` are the medians over them,
    ``spread`` their [min, max], ``nominal_axes`` the nominal run's."""
    run_fields = dict(run_fields or {})
    seeds = seeds if seeds is not None else (1 if quick else DEFAULT_SEEDS)
    if not 1 <= seeds <= 50:
        from microlathe_sim.errors import MicrolatheError

        raise MicrolatheError(f"--seeds must be between 1 and 50, got {seeds}")
    t0 = time.perf_counter()
    machine = machine or Machine.load()
    xml = machine.xml
    plan = Plan.quick() if quick else Plan.full()
    workers = workers or default_workers()
    n_runs = len(TRAJECTORY_ORDER) * len(CONTROLLER_LABELS) * seeds + 2  # + sine_pp pi, rm
    bar = Progress(2 * len(AXES) + 2 + 2 * len(plan.scan_omega_n) + n_runs, prefix="reproduce ",
                   enabled=progress)
    with TaskPool(workers) as pool:
        # every task is submitted as soon as its arguments are known, the workers kept busy
        # across the stages: the designs need the two identifications alone, and the best
        # wn's runs the scan alone (the other runs go on meanwhile)
        jobs = Jobs(pool, bar)
        jobs.submit(task_identify, [
            (f"identify {a}", (xml, a, plan.identification_s, plan.prbs_amplitude, run_fields))
            for a in AXES])
        jobs.submit(task_identify, [
            (f"identify {a} at the tests' speed",
             (xml, a, plan.identification_s, operating_point_command(machine, run_fields, a),
              run_fields))
            for a in AXES])
        jobs.submit(task_fine, [("drive curve", (xml, run_fields, "curve")),
                                ("fine positioning", (xml, run_fields))])
        ident = {a: jobs.result(f"identify {a}") for a in AXES}
        pi_kw = {a: _pi_kwargs(ident[a], plan.pi_dead_zone_um) for a in AXES}
        rm320 = {a: _rm_kwargs(ident[a], PAPER_OMEGA_N, "paper") for a in AXES}
        rmt = {a: _rm_kwargs(ident[a], PAPER_OMEGA_N, "tustin") for a in AXES}
        d = plan.durations_s
        variants = [seed_variant(ident, k, run_fields) for k in range(seeds)]

        def designs(c: str, k: int, wn: float = PAPER_OMEGA_N) -> dict:
            idk = variants[k][0]
            if c == "pi":
                return {a: _pi_kwargs(idk[a], plan.pi_dead_zone_um) for a in AXES}
            return {a: _rm_kwargs(idk[a], wn, "tustin" if c == "rm_tustin" else "paper")
                    for a in AXES}

        def run_tasks(c: str, wn: float = PAPER_OMEGA_N) -> list:
            base = "pi" if c == "pi" else "rm"
            return [(f"{traj} {c}" + (f" seed {k}" if k else ""),
                     (xml, traj, base, designs(c, k, wn), d[traj], trace and k == 0,
                      variants[k][1]))
                    for traj in TRAJECTORY_ORDER for k in range(seeds)]

        # stage 2: the scan (first: the best wn's runs wait for it) and every run that does
        # not depend on it
        tasks = []
        for wn in plan.scan_omega_n:
            kw = {"x": _rm_kwargs(ident["x"], wn, "paper")}
            tasks.append((f"scan {wn:g} linear", (xml, "linear", "rm", kw, d["linear"], False,
                                                  run_fields)))
            tasks.append((f"scan {wn:g} sine", (xml, "sine", "rm", kw, min(d["sine"], 1.0),
                                                False, run_fields)))
        jobs.submit_batched(task_runs, tasks)
        tasks = []
        for c in ("pi", "rm", "rm_tustin"):
            tasks += run_tasks(c)
        # the sine with the paper's amplitude read as peak to peak (10 um peak), nominal runs
        for c in ("pi", "rm"):
            tasks.append((f"sine_pp {c}", (xml, "sine_pp", c, designs(c, 0), d["sine"], False,
                                           run_fields)))
        jobs.submit_batched(task_runs, tasks)
        scan = []
        for wn in plan.scan_omega_n:
            lin = jobs.result(f"scan {wn:g} linear").metrics["axes"]["x"]
            sin = jobs.result(f"scan {wn:g} sine").metrics["axes"]["x"]
            score = 0.5 * (lin["tracking_max_abs_error_um"] + sin["tracking_max_abs_error_um"])
            scan.append({"omega_n": wn, "score_um": score,
                         "linear_tracking_max_abs_error_um": lin["tracking_max_abs_error_um"],
                         "sine_tracking_max_abs_error_um": sin["tracking_max_abs_error_um"],
                         "max_pole_magnitude": _stability(ident["x"], wn, "paper")})
        best = min(scan, key=lambda r: r["score_um"])["omega_n"]
        rmb = {a: _rm_kwargs(ident[a], best, "paper") for a in AXES}
        if best != PAPER_OMEGA_N:
            jobs.submit_batched(task_runs, run_tasks("rm_best", best))
        done = jobs.all()
        fine, curve = done["fine positioning"], done["drive curve"]
        if best == PAPER_OMEGA_N:  # the same controller: reuse its runs
            for key in [k for k in done if k.split(" ")[1:2] == ["rm"]]:
                done[key.replace(" rm", " rm_best", 1)] = done[key]
                bar.step(f"{key.replace(' rm', ' rm_best', 1)} (= rm)")
    experiments = {(traj, c): done[f"{traj} {c}"] for traj in TRAJECTORY_ORDER
                   for c in CONTROLLER_LABELS}
    kwargs_x = {"pi": pi_kw["x"], "rm": rm320["x"], "rm_best": rmb["x"], "rm_tustin": rmt["x"]}
    references = reference_rows(machine, ident["x"], kwargs_x, d, run_fields)
    runs = []
    for (traj, c), ex in experiments.items():
        metrics = [done[f"{traj} {c}" + (f" seed {k}" if k else "")].metrics
                   for k in range(seeds)]
        keys = ("radial_error_max_um", "radial_error_rms_um", "measured_radial_error_max_um",
                "measured_radial_error_rms_um")
        per_seed = [{"axes": m["axes"], **{k: m[k] for k in keys if k in m}} for m in metrics]
        med, rng = _spread(per_seed)
        entry = {"trajectory": traj, "controller": c, "label": CONTROLLER_LABELS[c],
                 "duration_s": ex.result.sim_s, "axes": med["axes"],
                 "warnings": ex.warnings, "seeds": seeds,
                 "nominal_axes": ex.metrics["axes"]}
        for key in keys:
            if key in med:
                entry[key] = med[key]
        if seeds > 1:
            entry["spread"] = rng
            entry["per_seed"] = per_seed
        entry["wall_s"] = ex.metrics["wall_s"]
        runs.append(entry)
    identification = {}
    for a in AXES:
        i = ident[a]
        identification[a] = {k: v for k, v in i.items() if not k.startswith("_")}
        identification[a]["paper_alpha1"] = PAPER_ALPHA1
        identification[a]["paper_alpha2"] = PAPER_ALPHA2
        identification[a]["alpha1_vs_paper"] = i["alpha1"] / PAPER_ALPHA1 - 1
        identification[a]["alpha2_vs_paper"] = i["alpha2"] / PAPER_ALPHA2 - 1
        identification[a]["calibrated"] = True  # the agreement is fitted (CALIBRATED)
        op = done[f"identify {a} at the tests' speed"]
        identification[a]["at_operating_point"] = {
            k: op[k] for k in ("alpha1", "alpha2", "fit_ratio", "signal")}
        identification[a]["at_operating_point"]["command"] = operating_point_command(
            machine, run_fields, a)
    cfg = RunConfig(**run_fields).resolve(machine)
    des = machine.design
    stribeck = cfg.friction == "stribeck"
    summary = {
        "identification": identification,
        "design": {
            "pi": {a: {"kp": pi_kw[a]["kp"], "ki": pi_kw[a]["ki"],
                       "dead_zone_um": pi_kw[a]["dead_zone_um"],
                       "rule": "symmetric optimum, T = alpha1/alpha2 + D"} for a in AXES},
            "rm": {"discretization": "paper (eq. 12, forward difference)",
                   "omega_n_paper": PAPER_OMEGA_N, "omega_n_best": best,
                   "scan_score": "mean of tracking max-abs error (after 0.1 s), linear and "
                                 "sine, x axis",
                   "scan": scan,
                   "max_pole_magnitude": {
                       "rm": {a: _stability(ident[a], PAPER_OMEGA_N, "paper") for a in AXES},
                       "rm_best": {a: _stability(ident[a], best, "paper") for a in AXES},
                       "rm_tustin": {a: _stability(ident[a], PAPER_OMEGA_N, "tustin")
                                     for a in AXES}}},
        },
        "runs": runs,
        "reference_rows": references,
        "sine_peak_to_peak": {c: done[f"sine_pp {c}"].metrics["axes"]["x"] for c in ("pi", "rm")},
        "calibration": {"calibrated": True,
                        "values": {k: getattr(des, k) for k in CALIBRATED},
                        "fitted_to": CALIBRATED},
        "paper": PAPER,
        "machine": {"command_gain_um": cfg.command_gain_um,
                    "command_gain_z_um": cfg.command_gain_z_um,
                    "drive_sequence": cfg.drive_sequence,
                    "presliding_law": des.guide_presliding_law,
                    "command_latency_s": cfg.command_latency_s,
                    "fine_threshold_um": cfg.fine_threshold_um,
                    "timestep_s": machine.timestep_s,
                    "phase_strides": list(machine.phase_strides),
                    "pzt_stroke_um": des.pzt_stroke_m * 1e6,
                    "total_mass_g": machine.total_mass_kg() * 1e3,
                    "cycle_hz": des.cycle_hz,
                    "encoder_resolution_um": des.encoder_resolution_m * 1e6,
                    "servo_period_s": cfg.servo_period_s,
                    "spindle_rated_rpm": machine.spindle_rated_rpm,
                    "command_pulse_um": des.command_pulse_m * 1e6,
                    "pzt_hysteresis_ratio": des.pzt_hysteresis_ratio},
        "friction": {"mode": cfg.friction,
                     "presliding_um": des.guide_presliding_m * 1e6,
                     "static_ratio": des.guide_static_ratio if stribeck else 1.0,
                     "stribeck_velocity_mm_s": (des.guide_stribeck_velocity_m_s * 1e3
                                                if stribeck else None),
                     "main_friction_n": des.main_friction_n,
                     "rigid_dead_band_um": des.dead_band_m * 1e6},
        "fine_positioning": fine,
        "drive_curve": curve,
        "seeds": {"count": seeds, "noise_um": SEED_NOISE_UM if seeds > 1 else None,
                  "alpha_spread": SEED_ALPHA_SPREAD if seeds > 1 else None,
                  "variants": [{"seed": k,
                                "alpha1": {a: v[0][a]["alpha1"] for a in AXES},
                                "alpha2": {a: v[0][a]["alpha2"] for a in AXES},
                                "encoder_noise_um": v[1].get("encoder_noise_um", 0.0)}
                               for k, v in enumerate(variants)]},
        "quick": quick,
        "workers": workers,
        "wall_s": time.perf_counter() - t0,
    }
    return summary, {"identification": ident, "experiments": experiments}


def reference_rows(machine: Machine, ident: dict, kwargs: dict, durations: dict,
                   run_fields: dict | None = None) -> dict:
    """What loops without the machine would make on the linear and sine tests, x axis, per
    controller: the ideal continuous Hd2 at the controller's wn (PI: the paper's 320), and the
    same controller (its gains, discretisation and saturation) around the identified eq. 10
    model sampled with a ZOH: no friction, no drive, no latency. Each as the ramp and reversal
    metrics of ``closed_loop.ramp_metrics``; plus the reversal's least error dv x T of any loop
    that only reacts."""
    import numpy as np

    from controllers import PI
    from controllers.analysis import ideal_error_um, sampled_loop_error_um
    from microlathe_sim.experiments.closed_loop import ramp_metrics
    from microlathe_sim.experiments.trajectories import (
        LINEAR_SPEED_UM_S,
        TRAJECTORIES,
        reversal_bound_um,
    )
    from microlathe_sim.servo import full_stroke_command

    cfg = RunConfig(**(run_fields or {}))
    period = cfg.servo_period_s
    limit = full_stroke_command(machine, cfg)
    out: dict = {"reversal_bound_um": reversal_bound_um(2 * LINEAR_SPEED_UM_S, period),
                 "plant": {"alpha1": ident["alpha1"], "alpha2": ident["alpha2"],
                           "axis": "x", "source": "identified"},
                 "rows": {}}
    for traj in ("linear", "sine"):
        t = np.arange(0.0, durations[traj] + 1e-9, period)
        ref = TRAJECTORIES[traj].references("x")["x"](t)
        for c, kw in kwargs.items():
            wn = kw.get("omega_n", PAPER_OMEGA_N)
            ctl = (PI(period_s=period, output_limit=limit, **kw) if c == "pi" else
                   ReferenceModel(period_s=period, output_limit=limit, warn=False, **kw))
            e_loop = sampled_loop_error_um(ctl, ref, alpha1=ident["alpha1"],
                                           alpha2=ident["alpha2"], period_s=period)
            e_ideal = ideal_error_um(ref, t, omega_n=wn)
            loop = ramp_metrics(TRAJECTORIES[traj], t, e_loop, e_loop)
            ideal = ramp_metrics(TRAJECTORIES[traj], t, e_ideal, e_ideal)
            out["rows"].setdefault(traj, {})[c] = {
                "omega_n": wn,
                "ideal_hd2_ramp_max_abs_error_um": ideal["ramp_max_abs_error_um"],
                "paper_loop_ramp_max_abs_error_um": loop["ramp_max_abs_error_um"],
                **({"paper_loop_reversal_max_abs_error_um": loop["reversal_max_abs_error_um"]}
                   if "reversal_max_abs_error_um" in loop else {}),
            }
    return out


def find_run(summary: dict, trajectory: str, controller: str) -> dict:
    for r in summary["runs"]:
        if r["trajectory"] == trajectory and r["controller"] == controller:
            return r
    raise KeyError((trajectory, controller))


PI_STUDY_AXES = ("pi.dead_zone_um", "pi.kp")
"""The grid a ``reproduce --pi-study`` folder must span (studies/pi_dead_zone*.toml)."""


def read_pi_study(folder) -> dict:
    """A finished ``microlathe study`` of PI's dead band and gain (``studies/pi_dead_zone.toml``
    on the step, ``pi_dead_zone_linear.toml`` on the linear test) for REPORT.md: its name,
    trajectory, metrics and ok rows, and its grid figure's path; refused with one line (before
    any work) when the folder is not such a study."""
    import csv
    import json
    import tomllib
    from pathlib import Path

    from microlathe_sim.errors import MicrolatheError

    folder = Path(folder)
    need = [folder / n for n in ("spec.toml", "results.csv", "summary.json")]
    missing = [p.name for p in need if not p.is_file()]
    if missing:
        raise MicrolatheError(f"--pi-study {folder}: no {', '.join(missing)} there (give the "
                              "--out folder of microlathe study studies/pi_dead_zone.toml)")
    try:
        spec = tomllib.loads(need[0].read_text())
    except tomllib.TOMLDecodeError as err:
        raise MicrolatheError(f"--pi-study {need[0]}: {err}") from None
    params = tuple(spec.get("parameters", {}))
    if spec.get("controller") != "pi" or set(params) != set(PI_STUDY_AXES):
        raise MicrolatheError(f"--pi-study {folder}: a study of pi over "
                              f"{' and '.join(PI_STUDY_AXES)} is needed, this one is of "
                              f"{spec.get('controller')!r} over {', '.join(params) or 'nothing'}")
    metrics = list(spec.get("metrics", []))
    with open(need[1], newline="") as fh:
        rows = [{k: float(r[k]) for k in (*PI_STUDY_AXES, *metrics)}
                for r in csv.DictReader(fh) if r.get("status") == "ok"]
    name = Path(str(json.loads(need[2].read_text()).get("spec", folder.name))).stem
    grid = folder / "grid.png"
    return {"name": str(name), "trajectory": spec.get("trajectory"), "metrics": metrics,
            "rows": rows, "duration_s": spec.get("duration_s"),
            "_figure": str(grid) if grid.is_file() else None}
