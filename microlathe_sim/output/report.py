"""REPORT.md of a reproduce run: the paper's numbers beside the simulated ones, and a discussion.

Every number in the report is formatted from ``summary.json`` (three decimals for um); the tests
parse the tables back and compare.
"""

from __future__ import annotations

import datetime as _dt

from microlathe_sim.experiments.reproduce import distinct_controllers


def f3(x: float) -> str:
    return f"{x:.3f}"


def _run(summary, traj, ctrl):
    for r in summary["runs"]:
        if r["trajectory"] == traj and r["controller"] == ctrl:
            return r
    raise KeyError((traj, ctrl))


def _x(summary, traj, ctrl, key):
    return _run(summary, traj, ctrl)["axes"]["x"][key]


CTRLS = ("pi", "rm", "rm_best", "rm_tustin")


def _spread(summary, traj, ctrl, key, radial: bool = False):
    """The [min, max] of a number over the seeds, or None (one seed)."""
    spread = _run(summary, traj, ctrl).get("spread")
    if not spread:
        return None
    return spread.get(key) if radial else spread["axes"]["x"].get(key)


def results_rows(summary) -> list[tuple[str, str, str, str, list]]:
    """(test, metric, paper PI, paper RM, [(median, [min, max] or None) for CTRLS]) of the
    main table."""
    rows = []

    def row(test, metric, paper_pi, paper_rm, traj, key, radial=False):
        def get(c):
            v = _run(summary, traj, c)[key] if radial else _x(summary, traj, c, key)
            return v, _spread(summary, traj, c, key, radial)
        rows.append((test, metric, paper_pi, paper_rm, [get(c) for c in CTRLS]))

    row("linear", "max following error after 0.1 s [um]", "0.9", "< 0.5", "linear",
        "tracking_max_abs_error_um")
    row("linear", "max error along the ramps (+-0.1 s of the reversal out) [um]", "0.9",
        "< 0.5", "linear", "ramp_max_abs_error_um")
    row("linear", "max error at the reversal (+-0.1 s) [um]", "", "", "linear",
        "reversal_max_abs_error_um")
    row("linear", "max following error, whole run [um]", "", "", "linear", "max_abs_error_um")
    row("linear", "RMS following error [um]", "", "", "linear", "rms_error_um")
    row("sine", "max following error after 0.1 s [um]", "(oscillates more)", "< 0.5", "sine",
        "tracking_max_abs_error_um")
    row("sine", "RMS following error [um]", "", "", "sine", "rms_error_um")
    row("step", "steady-state error, mean of last 0.5 s [um]", "about 0.3", "< 0.1", "step",
        "steady_state_error_um")
    row("step", "peak-to-peak oscillation, last 0.5 s [um]", "less", "more", "step",
        "oscillation_pp_um")
    row("step", "overshoot [um]", "", "", "step", "overshoot_um")
    row("circle", "max radial error [um]", "worse", "fits better", "circle",
        "radial_error_max_um", radial=True)
    row("circle", "RMS radial error [um]", "", "", "circle", "radial_error_rms_um", radial=True)
    return rows


def spread_cell(value, rng) -> str:
    """``median [min, max]`` over the seeds, or the value alone."""
    if rng is None:
        return f3(value)
    return f"{f3(value)} [{f3(rng[0])}, {f3(rng[1])}]"


def _verdict(ok: bool) -> str:
    return "holds" if ok else "does not hold"


REVERSAL_S = 1.25  # the linear test reverses here (experiments/trajectories.py)


def _where_the_peak_is(summary) -> str:
    """Where each controller's largest linear-test error falls: at the reversal or not."""
    parts = []
    for c, label in (("pi", "PI"), ("rm", "RM eq. 12")):
        t = _x(summary, "linear", c, "tracking_max_abs_error_time_s")
        where = "at the reversal" if abs(t - REVERSAL_S) <= 0.1 else "away from the reversal"
        parts.append(f"{label}'s largest error falls at t = {t:.3f} s, {where} "
                     f"({REVERSAL_S:g} s)")
    return "; ".join(parts) + "."


def _wins_and_losses(summary) -> str:
    """Every table metric where PI beats RM (eq. 12, wn 320) and where RM beats PI."""
    pi_wins, rm_wins = [], []
    for test, metric, _p, _r, values in results_rows(summary):
        pi, rm = abs(values[0][0]), abs(values[1][0])  # every row: smaller is better
        if f3(pi) == f3(rm):
            continue
        if pi < rm:
            pi_wins.append(f"{test} {metric} ({f3(pi)} vs {f3(rm)})")
        else:
            rm_wins.append(f"{test} {metric} ({f3(rm)} vs {f3(pi)})")
    return ("**Wins and losses, PI against RM eq. 12 at wn = 320, same run.** RM is lower on: "
            + ("; ".join(rm_wins) or "nothing") + ". PI is lower on: "
            + ("; ".join(pi_wins) or "nothing") + ".")


def discussion(summary) -> list[str]:
    """Short statements, each computed from the numbers, on every claim of the paper."""
    out = []
    best = summary["design"]["rm"]["omega_n_best"]
    poles = summary["design"]["rm"]["max_pole_magnitude"]
    lin_pi = _x(summary, "linear", "pi", "tracking_max_abs_error_um")
    lin_rm = _x(summary, "linear", "rm", "tracking_max_abs_error_um")
    lin_rmb = _x(summary, "linear", "rm_best", "tracking_max_abs_error_um")
    lin_rmt = _x(summary, "linear", "rm_tustin", "tracking_max_abs_error_um")
    out.append(
        f"**Linear, PI 0.9 um -> RM < 0.5 um.** Simulated: PI {f3(lin_pi)} um, RM (eq. 12, "
        f"wn = 320) {f3(lin_rm)} um, RM at the best wn = {best:g} {f3(lin_rmb)} um, RM Tustin "
        f"{f3(lin_rmt)} um. RM better than PI: {_verdict(min(lin_rm, lin_rmb) < lin_pi)}; "
        f"RM below 0.5 um: {_verdict(min(lin_rm, lin_rmb, lin_rmt) < 0.5)}. "
        + _where_the_peak_is(summary))
    sin_rm = _x(summary, "sine", "rm", "tracking_max_abs_error_um")
    sin_rmb = _x(summary, "sine", "rm_best", "tracking_max_abs_error_um")
    sin_pi = _x(summary, "sine", "pi", "tracking_max_abs_error_um")
    out.append(
        f"**Sine, RM < 0.5 um.** Simulated RM {f3(sin_rm)} um (eq. 12, wn = 320), "
        f"{f3(sin_rmb)} um (best wn), PI {f3(sin_pi)} um: RM below 0.5 um "
        f"{_verdict(min(sin_rm, sin_rmb) < 0.5)}; RM better than PI "
        f"{_verdict(min(sin_rm, sin_rmb) < sin_pi)}.")
    ss_pi = abs(_x(summary, "step", "pi", "steady_state_error_um"))
    ss_rm = abs(_x(summary, "step", "rm", "steady_state_error_um"))
    pp_pi = _x(summary, "step", "pi", "oscillation_pp_um")
    pp_rm = _x(summary, "step", "rm", "oscillation_pp_um")
    pp_rmt = _x(summary, "step", "rm_tustin", "oscillation_pp_um")
    out.append(
        f"**Step: RM steady-state error < 0.1 um but more oscillation; PI about 0.3 um.** "
        f"Simulated |mean error| over the last 0.5 s: PI {f3(ss_pi)} um, RM {f3(ss_rm)} um "
        f"(RM < 0.1 um: {_verdict(ss_rm < 0.1)}; PI near 0.3 um: "
        f"{_verdict(0.15 <= ss_pi <= 0.45)}). Oscillation peak to peak: PI {f3(pp_pi)} um, "
        f"RM {f3(pp_rm)} um (RM oscillates more: {_verdict(pp_rm > pp_pi)}), RM Tustin "
        f"{f3(pp_rmt)} um. "
        + (f"The linear analysis explains it: eq. 12 at wn = 320 puts a closed-loop pole at "
           f"|z| = {f3(poles['rm']['x'])} (x axis, identified model), outside the unit circle; "
           "on the machine the command saturates at the full step, so the instability becomes "
           "a bounded oscillation around the target whose mean is close to zero. "
           if poles["rm"]["x"] > 1.0 else
           f"The linear analysis does not explain it: eq. 12 at wn = 320 keeps every "
           f"closed-loop pole inside the unit circle (largest |z| = {f3(poles['rm']['x'])}, x "
           "axis, identified model), so the oscillation comes from the machine's "
           "nonlinearities (saturation, friction, quantisation). ")
        + f"Discretised by Tustin (|z| = {f3(poles['rm_tustin']['x'])}) the same R(s) "
        + (("does not oscillate at all (below 1 nm peak to peak). " if pp_rmt < 1e-3 else
            f"oscillates {pp_rm / pp_rmt:.1f} times less. ") if pp_rmt < 0.5 * pp_rm
           else "oscillates about as much (so the instability is not the whole story). ")
        + ("PI settles finer than the paper's 0.3 um here, with the friction modelled in this "
           f"run ({friction_label(summary)}); a larger dead zone than the one count "
           f"({summary['design']['pi']['x']['dead_zone_um']:g} um) used here is a candidate"
           + _dead_zone_study_words(summary) + "." if ss_pi < 0.15 else ""))
    if best == 320:
        out.append(
            "**The scan's best wn is the paper's 320**, although the linear analysis puts eq. "
            "12's loop outside the unit circle there: on the machine the saturated, bounded "
            "oscillation costs less tracking error than the slower stable settings. The columns "
            "'RM eq. 12, wn 320' and the best wn are then the same runs.")
    else:
        out.append(
            f"**The scan's best wn is {best:g}** (paper: 320); its largest closed-loop pole is "
            f"|z| = {f3(poles['rm_best']['x'])}.")
    out.append(_wins_and_losses(summary))
    c_pi = _run(summary, "circle", "pi")["radial_error_max_um"]
    c_rm = _run(summary, "circle", "rm")["radial_error_max_um"]
    c_rmb = _run(summary, "circle", "rm_best")["radial_error_max_um"]
    out.append(
        f"**Circle: RM fits better.** Max radial error: PI {f3(c_pi)} um, RM {f3(c_rm)} um, "
        f"RM best wn {f3(c_rmb)} um: {_verdict(min(c_rm, c_rmb) < c_pi)}.")
    ident = summary["identification"]
    out.append(
        "**Identification.** alpha1 and alpha2 land within "
        f"{100 * max(abs(ident[a]['alpha1_vs_paper']) for a in ident):.0f} % and "
        f"{100 * max(abs(ident[a]['alpha2_vs_paper']) for a in ident):.0f} % of the paper's. "
        "This agreement is by construction, not a prediction: the drive's command gain and its "
        "command latency were calibrated on the x axis so that it holds there (model/README.md, "
        "'Calibration'; z follows from the same drive). The controllers are then designed from "
        "the identified values, as in the paper.")
    out.append(
        "**What the simulation cannot say.** The real machine's PI gains, its dead zone and "
        "the circle's speed are not published; the gains here come from a tuning rule "
        "(symmetric optimum), the dead zone is one encoder count and the circle takes 2 s. "
        f"Friction: {friction_label(summary)}; the clamp is a switched friction force.")
    return out


def friction_label(summary) -> str:
    """The run's friction model in words, from its summary (older summaries: rigid)."""
    f = summary.get("friction") or {"mode": "native", "presliding_um": 0.0, "static_ratio": 1.0}
    contact = (f"pre-sliding {f['presliding_um']:g} um" if f["presliding_um"] > 0
               else "rigid Coulomb contacts")
    if f["mode"] == "stribeck":
        return (f"{contact}, breakaway {f['static_ratio']:g} x kinetic (Stribeck velocity "
                f"{f['stribeck_velocity_mm_s']:g} mm/s)")
    return f"{contact}, static = kinetic"


def claims_rows(summary) -> list[tuple[str, float | None]]:
    """The paper's claims as numbers of one run (x axis; circle both), for side-by-side."""
    def x(traj, ctrl, key):
        return _x(summary, traj, ctrl, key)

    rows = [
        ("PI, linear: max following error after 0.1 s [um] (paper 0.9)",
         x("linear", "pi", "tracking_max_abs_error_um")),
        ("RM eq. 12, linear: max following error after 0.1 s [um] (paper < 0.5)",
         x("linear", "rm", "tracking_max_abs_error_um")),
        ("RM eq. 12, sine: max following error after 0.1 s [um] (paper < 0.5)",
         x("sine", "rm", "tracking_max_abs_error_um")),
        ("PI, step: steady-state error [um] (paper about 0.3)",
         abs(x("step", "pi", "steady_state_error_um"))),
        ("PI, step: limit cycle, peak to peak over the last 0.5 s [um] (paper: less than RM)",
         x("step", "pi", "oscillation_pp_um")),
        ("RM eq. 12, step: steady-state error [um] (paper < 0.1)",
         abs(x("step", "rm", "steady_state_error_um"))),
        ("RM eq. 12, step: oscillation, peak to peak [um] (paper: more than PI)",
         x("step", "rm", "oscillation_pp_um")),
        ("PI, circle: max radial error [um] (paper: worse than RM)",
         _run(summary, "circle", "pi")["radial_error_max_um"]),
        ("RM eq. 12, circle: max radial error [um] (paper: fits better)",
         _run(summary, "circle", "rm")["radial_error_max_um"]),
    ]
    for a, i in summary["identification"].items():
        rows.append((f"identified alpha1, {a} (paper 6.67e-06)", i["alpha1"]))
        rows.append((f"identified alpha2, {a} (paper 0.0033)", i["alpha2"]))
    for f in summary.get("fine_positioning", []):
        rows.append((f"fine move of {f['commanded_um']:g} um from rest: slide moved [um]",
                     f["moved_um"]))
    return rows


def _val(summary, traj, ctrl, key, radial=False):
    """(median, [min, max] or None) of a run's number (x axis unless ``radial``)."""
    v = _run(summary, traj, ctrl)[key] if radial else _x(summary, traj, ctrl, key)
    return v, _spread(summary, traj, ctrl, key, radial)


def _below(value, rng, limit: float) -> str:
    """The verdict of a claim "below ``limit``" from the median, with the range's word."""
    ok = abs(value) < limit
    word = "reproduced" if ok else "missed"
    if rng is not None and (min(abs(r) for r in rng) < limit) != (max(abs(r) for r in rng)
                                                                  < limit):
        word += " (the range straddles it)"
    return word


def _about(value, rng, target: float, factor: float = 1.5) -> str:
    """"About ``target``": within ``factor`` of it either way (the paper reads its figures by
    eye; 1.5 is the width of such a reading at these scales)."""
    def near(v):
        return target / factor <= abs(v) <= target * factor
    word = "reproduced" if near(value) else "missed"
    if rng is not None and near(rng[0]) != near(rng[1]):
        word += " (the range straddles it)"
    return word


def _less(a, b) -> str:
    return "reproduced" if a[0] < b[0] else "missed"


def claims_table(summary) -> list[tuple[str, str, str, str, str]]:
    """Every claim of the paper checked on this run: (area, claim, paper, simulated, verdict).
    Verdicts are computed from the numbers: reproduced, matched by calibration (the machine's
    values were fitted to it), missed (with the mechanism the run measures), modelled as given
    (a design value the model takes), not in this run (another command measures it) or not
    modelled."""
    m, d = summary.get("machine", {}), summary["design"]
    rows = []

    def add(area, claim, paper, sim, verdict):
        rows.append((area, claim, paper, sim, verdict))

    def cell(v):
        return spread_cell(*v)

    if "total_mass_g" in m:
        add("machine", "weighs 100 g", "100 g", f"{m['total_mass_g']:.1f} g",
            "modelled as given" if abs(m["total_mass_g"] / 100 - 1) < 0.05 else "missed")
        add("machine", "spindle up to 15,000 rpm (1.2 W d.c. motor)", "15000 rpm",
            f"{m['spindle_rated_rpm']:.0f} rpm (no-load at 6 V)", "modelled as given")
        add("machine", "62.5 nm encoders", "0.0625 um", f"{m['encoder_resolution_um']:g} um",
            "modelled as given")
        add("drive", "step feed repeated at 200 Hz", "200 Hz", f"{m['cycle_hz']:g} Hz",
            "modelled as given")
        add("drive", "feed rate 0.4 mm/s at 200 Hz", "0.4 mm/s",
            f"full step {m['pzt_stroke_um']:.3f} um swing (`microlathe feed`: docs)",
            "matched by calibration")
        curve = summary.get("drive_curve")
        if curve:
            mono = curve["monotone"]
            add("drive", "step sequence optimised for smooth feed motion", "",
                f"`{curve['sequence']}` sequence: the move per cycle over "
                f"{len(curve['d_um'])} steady commands from 0 to the full move is "
                + ("monotone" if mono else "not monotone (a hole)")
                + f", smallest {f3(curve['smallest_move_um'])} um (`microlathe drive-curve`)",
                "modelled as given" if mono else "missed")
        add("drive", "PI considers the PZTs' hysteresis", "",
            f"Prandtl-Ishlinskii loop, ratio {m['pzt_hysteresis_ratio']:g}", "modelled as given")
        add("servo", "servo cycle 5 ms, system resolution 0.1 um", "5 ms, 0.1 um",
            f"{1000 * m['servo_period_s']:g} ms, {m['command_pulse_um']:g} um",
            "modelled as given")
    for a, i in summary["identification"].items():
        cal = "matched by calibration" if a == "x" else (
            "reproduced" if abs(i["alpha1_vs_paper"]) < 0.1 else
            "missed (one latency for both axes, calibrated on x)")
        add("identification", f"alpha1, {a} axis", "6.67e-06",
            f"{i['alpha1']:.4g} ({100 * i['alpha1_vs_paper']:+.1f} %)", cal)
        cal2 = "matched by calibration"  # each axis's command gain
        add("identification", f"alpha2, {a} axis", "0.0033",
            f"{i['alpha2']:.4g} ({100 * i['alpha2_vs_paper']:+.1f} %)", cal2)
    best = d["rm"]["omega_n_best"]
    add("servo", "best performance at wn = 320", "320", f"{best:g} (best of the scan)",
        "reproduced" if best == 320 else "missed")
    pole = d["rm"]["max_pole_magnitude"]["rm"]["x"]
    rm_why = (f"; eq. 12 at wn 320 is unstable on the identified plant (|z| = {f3(pole)}) and "
              "saturates" if pole > 1 else "")
    ref = (summary.get("reference_rows") or {}).get("rows", {})
    pi_lin, rm_lin = (_val(summary, "linear", c, "ramp_max_abs_error_um") for c in ("pi", "rm"))
    pi_ref = ref.get("linear", {}).get("pi", {}).get("paper_loop_ramp_max_abs_error_um")
    v = _about(*pi_lin, 0.9)
    if v.startswith("missed") and pi_ref is not None:
        v += (f"; the same PI on the identified eq. 10 model, no friction, lags "
              f"{f3(pi_ref)} um along the ramps")
    add("linear test", "PI following error (read along the ramps)", "0.9 um", cell(pi_lin), v)
    v = _below(*rm_lin, 0.5)
    add("linear test", "RM following error (read along the ramps)", "< 0.5 um", cell(rm_lin),
        v + (rm_why if v.startswith("missed") else ""))
    pi_rms, rm_rms = (_val(summary, "linear", c, "rms_error_um") for c in ("pi", "rm"))
    add("linear test", "RM strongly reduces PI's oscillations (RMS error)", "RM < PI",
        f"PI {cell(pi_rms)}, RM {cell(rm_rms)}", _less(rm_rms, pi_rms))
    pi_s, rm_s = (_val(summary, "sine", c, "rms_error_um") for c in ("pi", "rm"))
    add("sine test", "oscillation decreases with RM (RMS error)", "RM < PI",
        f"PI {cell(pi_s)}, RM {cell(rm_s)}", _less(rm_s, pi_s))
    rm_sine = _val(summary, "sine", "rm", "tracking_max_abs_error_um")
    v = _below(*rm_sine, 0.5)
    add("sine test", "RM following error", "< 0.5 um", cell(rm_sine),
        v + (rm_why if v.startswith("missed") else ""))
    spp = summary.get("sine_peak_to_peak")
    if spp:
        v = (spp["rm"]["tracking_max_abs_error_um"], None)
        add("sine test", "RM following error, the 20 um read as peak to peak (10 um peak)",
            "< 0.5 um", f"{cell(v)} (PI {f3(spp['pi']['tracking_max_abs_error_um'])})",
            _below(*v, 0.5))
    pi_pp, rm_pp = (_val(summary, "step", c, "oscillation_pp_um") for c in ("pi", "rm"))
    add("step test", "RM increases the steady-state oscillation", "RM > PI",
        f"PI {cell(pi_pp)}, RM {cell(rm_pp)} peak to peak", _less(pi_pp, rm_pp))
    rm_ss = _val(summary, "step", "rm", "steady_state_error_um")
    add("step test", "RM's error stays around zero", "< 0.1 um", cell(rm_ss), _below(*rm_ss, 0.1))
    pi_ss = _val(summary, "step", "pi", "steady_state_error_um")
    v = _about(*pi_ss, 0.3)
    if v.startswith("missed"):
        v += (f"; with a dead zone of {d['pi']['x']['dead_zone_um']:g} um (one count)"
              + _dead_zone_study_words(summary))
    add("step test", "PI keeps a larger steady-state error", "close to 0.3 um", cell(pi_ss), v)
    pi_c, rm_c = (_val(summary, "circle", c, "radial_error_max_um", radial=True)
                  for c in ("pi", "rm"))
    add("circle test", "RM fits the circle better (max radial error)", "RM < PI",
        f"PI {cell(pi_c)}, RM {cell(rm_c)}", _less(rm_c, pi_c))
    pi_cr, rm_cr = (_val(summary, "circle", c, "radial_error_rms_um", radial=True)
                    for c in ("pi", "rm"))
    add("circle test", "RM fits the circle better (RMS radial error)", "RM < PI",
        f"PI {cell(pi_cr)}, RM {cell(rm_cr)}", _less(rm_cr, pi_cr))
    fr = summary.get("friction", {})
    for f in summary.get("fine_positioning", []):
        if f["commanded_um"] == 0.1:
            add("servo", "a 0.1 um command is made (system resolution)", "0.1 um",
                f"{f3(f['moved_um'])} um from rest",
                "reproduced" if f["made_fraction"] > 0.5 else
                f"missed: {100 * f['made_fraction']:.0f} % of it made, "
                + (f"the {fr['presliding_um']:g} um pre-sliding contacts deflect first"
                   if fr.get("presliding_um") else
                   f"below the rigid dead band F/k = {f3(fr['rigid_dead_band_um'])} um"))
    add("machining", "1.5 um roughness in the feed direction (brass, diamond, PI)", "1.5 um",
        "MACHINING.md (`microlathe machine --compare`)", "not in this run")
    add("machining", "2.5 um roundness", "2.5 um", "MACHINING.md", "not in this run")
    tests = ("linear test", "sine test", "step test", "circle test")
    wins = sum(1 for r in rows if r[0] in tests and "RM" in r[1]
               and r[4].startswith("reproduced"))
    total = sum(1 for r in rows if r[0] in tests and "RM" in r[1])
    add("conclusion", "motion accuracy improved by RM instead of PI", "",
        f"{wins} of the {total} RM claims above hold",
        "reproduced" if wins > total / 2 else "missed")
    return rows


def claims_section(summary) -> list[str]:
    rows = claims_table(summary)
    count = {}
    for r in rows:
        key = r[4].split(" (")[0].split(";")[0].split(":")[0]
        count[key] = count.get(key, 0) + 1
    lines = ["\n## The paper's claims, one by one\n",
             f"{len(rows)} claims: " + ", ".join(f"{n} {k}" for k, n in count.items())
             + ". Each verdict is computed from this run's numbers (medians over the seeds "
               "where there are several; the range straddling the paper's value is said).\n",
             "| area | claim | paper | simulated | verdict |", "|---|---|---|---|---|"]
    lines += [f"| {a} | {c} | {p} | {s} | {v} |" for a, c, p, s, v in rows]
    return lines


PI_STUDY_TARGETS = {"step": ("steady_state_error_um", 0.3, "steady-state error, \"close to "
                              "0.3 um\""),
                     "linear": ("ramp_max_abs_error_um", 0.9, "following error along the "
                                "ramps, \"0.9 um\"")}
"""For each study trajectory: the metric that the paper's PI figure is read from, the figure,
and its words."""


def pi_study_matches(study) -> tuple[str, float, list[dict]] | None:
    """(metric, target, the study's cells within a factor 1.5 of the paper's PI figure)."""
    target = PI_STUDY_TARGETS.get(study.get("trajectory"))
    if not target or target[0] not in study["metrics"]:
        return None
    metric, value, _ = target
    return metric, value, [r for r in study["rows"]
                           if value / 1.5 <= abs(r[metric]) <= value * 1.5]


def _dead_zone_study_words(summary) -> str:
    """What the step's PI study (``--pi-study``) found of "close to 0.3 um", or where to run
    one."""
    study = next((st for st in summary.get("pi_studies") or []
                  if st.get("trajectory") == "step"), None)
    found = pi_study_matches(study) if study else None
    if not found:
        return (", not tested in this run (`microlathe study studies/pi_dead_zone.toml` grids "
                "PI's dead band against its gain on the step)")
    bands = sorted({r["pi.dead_zone_um"] for r in found[2]})
    if not bands:
        return (f": the step study below finds no cell of its {len(study['rows'])} within a "
                "factor 1.5 of 0.3 um")
    return (f": the step study below puts 0.3 um (within a factor 1.5) at dead bands of "
            f"{', '.join(f'{b:g}' for b in bands)} um, {len(found[2])} of its "
            f"{len(study['rows'])} cells")


def pi_study_section(summary) -> list[str]:
    """Where the paper's PI figures fall on a grid of dead band and gain (``--pi-study``)."""
    studies = summary.get("pi_studies") or []
    if not studies:
        return []
    count = summary["machine"].get("encoder_resolution_um", 0.0625)
    lines = ["\n## PI as the paper may have had it\n",
             "The paper gives neither PI's gains nor its dead zone. A grid study of both "
             "(`microlathe study`, passed in with `--pi-study`) shows where the paper's PI "
             f"figures fall; dead bands in encoder counts ({count:g} um), gains kp as given.\n"]
    for st in studies:
        found = pi_study_matches(st)
        if found is None:
            continue
        metric, value, hits = found
        words = PI_STUDY_TARGETS[st["trajectory"]][2]
        cells = sorted({(r["pi.dead_zone_um"] / count, r["pi.kp"]) for r in hits})
        where = ("; ".join(f"{dz:g} counts, kp {kp:.3g}" for dz, kp in cells)
                 if cells else "no cell")
        lines.append(f"- `{st['name']}` ({st['trajectory']} test, {len(st['rows'])} runs of "
                     f"{st['duration_s']:g} s): PI's {words}, within a factor 1.5 in "
                     f"{len(hits)} of {len(st['rows'])} cells: {where}.")
        if st.get("figure"):
            lines.append(f"\n![{st['name']}]({st['figure']})\n")
    return lines


def _cell(v) -> str:
    if v is None:
        return "-"
    return f"{v:.3g}" if abs(v) < 1e-2 and v != 0 else f3(v)


def compare_section(summary, compared) -> list[str]:
    """A table of the paper's claims: this run beside earlier runs (their folders)."""
    lines = ["## This run beside others: how the paper's claims move\n"]
    runs = [("this run", summary), *compared]
    lines.append("Columns: " + "; ".join(f"**{name}**: {friction_label(s)}"
                                         for name, s in runs) + ".\n")
    lines.append("| claim | " + " | ".join(name for name, _ in runs) + " |")
    lines.append("|---|" + "---|" * len(runs))
    tables = [dict(claims_rows(s)) for _, s in runs]
    for label, _ in claims_rows(summary):
        lines.append(f"| {label} | " + " | ".join(_cell(t.get(label)) for t in tables) + " |")
    return lines


def reference_section(summary, shown, heads) -> list[str]:
    """The loops without the machine that put the results in scale (x axis)."""
    ref = summary.get("reference_rows")
    if not ref:
        return []
    rows = ref["rows"]
    lines = ["\n## What loops without the machine would make (x axis)\n",
             "The paper read its figures along the ramps. Two loops without friction, drive or "
             "latency put the numbers above in scale: the ideal continuous Hd2 at each "
             "controller's wn (PI: the paper's 320), whose lag on a ramp of speed v is "
             "1.4 v / wn, and the same controller around the identified eq. 10 model sampled "
             f"with a ZOH (alpha1 {ref['plant']['alpha1']:.4g}, alpha2 "
             f"{ref['plant']['alpha2']:.4g}). At the linear test's reversal the reference's "
             f"velocity jumps by 200 um/s: in the servo period after it, before any correction "
             f"can act, the error of a loop that only reacts swings by dv x T = "
             f"{f3(ref['reversal_bound_um'])} um (from its lag along the ramp to that lag "
             "minus dv x T, so the largest |error| there can be below dv x T).\n",
             "| loop | test | " + " | ".join(heads[c] for c in shown) + " |",
             "|---|---|" + "---|" * len(shown)]
    for traj, label_key in (("linear", "linear"), ("sine", "sine")):
        r = rows.get(traj, {})
        for name, key in (("ideal Hd2, ramp max [um]", "ideal_hd2_ramp_max_abs_error_um"),
                          ("eq. 10 ZOH loop, ramp max [um]", "paper_loop_ramp_max_abs_error_um"),
                          ("eq. 10 ZOH loop, reversal max [um]",
                           "paper_loop_reversal_max_abs_error_um")):
            vals = [r.get(c, {}).get(key) for c in shown]
            if all(v is None for v in vals):
                continue
            cells = " | ".join("" if v is None else f3(v) for v in vals)
            lines.append(f"| {name} | {label_key} | {cells} |")
    return lines


FIGURE_CAPTIONS = {
    "identification.png": "The PRBS record, the identified model's free run beside the "
                          "measured position, the motion per period beside eq. 10's one-step "
                          "prediction, and its residual.",
    "scan.png": "RM's score and its largest closed-loop pole against omega_n.",
    "linear.png": "Linear test: response and following error per controller (the paper's "
                  "Fig. 6).",
    "sine.png": "Sine test: response and following error per controller (Fig. 7).",
    "step.png": "Step test: response and the settled error per controller (Fig. 8).",
    "circle.png": "Circle test: the radial error per controller, on one scale (Fig. 9).",
}
"""What each reproduce figure shows, printed under it where the report makes its claim."""


class _Figures:
    """The run's figures, each placed once, inline under the claim it supports."""

    def __init__(self, summary):
        self.names = list(summary.get("figures", []))
        self.placed: list[str] = []

    def __call__(self, *names: str) -> list[str]:
        out = []
        for name in names:
            if name in self.names and name not in self.placed:
                self.placed.append(name)
                out += [f"\n![{name}]({name})\n", f"*{FIGURE_CAPTIONS.get(name, name)}*\n"]
        return out

    def rest(self, lines: list[str]) -> list[str]:
        """The figures placed nowhere yet (a study's grid is placed by its own section)."""
        text = "\n".join(lines)
        return [n for n in self.names if n not in self.placed and f"]({n})" not in text]


def render(summary, compared=()) -> str:
    """REPORT.md of a reproduce run; ``compared``: (folder, summary) of earlier runs."""
    lines = []
    fig = _Figures(summary)
    q = " (quick: shortened durations)" if summary.get("quick") else ""
    lines.append("# Reproduction: reference model control of the micro-lathe (simulated)\n")
    lines.append(f"Made by `microlathe reproduce`{q} on "
                 f"{_dt.datetime.now(_dt.UTC):%Y-%m-%d %H:%M} UTC in "
                 f"{summary['wall_s']:.1f} s wall with {summary['workers']} worker(s). Paper: "
                 "Castillo-Castaneda and Okazaki, Meccanica 44 (2009) 457-464. All errors are "
                 "taken on the true slide position; `summary.json` holds every number, and the "
                 "encoder's view beside each.\n")
    lines.append("## Identified plant (eq. 10, G = 1/(alpha1 s^2 + alpha2 s), output in um; "
                 "calibrated)\n")
    lines.append("| axis | alpha1 | alpha2 | paper alpha1 | paper alpha2 | alpha1 vs paper | "
                 "alpha2 vs paper | fit |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for a, i in summary["identification"].items():
        lines.append(f"| {a} | {i['alpha1']:.4g} | {i['alpha2']:.4g} | 6.67e-06 | 0.0033 | "
                     f"{100 * i['alpha1_vs_paper']:+.1f} % | {100 * i['alpha2_vs_paper']:+.1f} % | "
                     f"{100 * i['fit_ratio']:.1f} % |")
    sig = next(iter(summary["identification"].values()))["signal"]
    lines.append(f"\nSignal: {sig} on the command, open loop; least squares on the ZOH-sampled "
                 "eq. 10 (`controllers/identification.py`).\n")
    cal = summary.get("calibration")
    if cal:
        lines.append("**Matched by calibration, not predicted**: the machine's "
                     + "; ".join(f"`{k}` = {v:.4g} ({cal['fitted_to'][k]})"
                                 for k, v in cal["values"].items())
                     + " (model/README.md gives the procedure). The agreement of alpha1 and "
                       "alpha2 with the paper is what these values were fitted for.\n")
    lines += fig("identification.png")  # (after the text a quote of this section copies)
    ops = {a: i["at_operating_point"] for a, i in summary["identification"].items()
           if "at_operating_point" in i}
    if ops:
        lines.append("## The model at the tests' operating point\n")
        lines.append("The same PRBS with the command of the linear test's 0.5 um a period ("
                     + ", ".join(f"+-{o['command']:.3g} on {a}" for a, o in ops.items())
                     + "): the plant a loop sees at the "
                     "tests' speed, beside the one above (the paper's signal, +-0.8, moves "
                     "0.8 x the command gain a cycle: a range the tests never visit).\n")
        lines.append("| axis | alpha2 | alpha2 there / alpha2 above | fit |")
        lines.append("|---|---|---|---|")
        for a, o in ops.items():
            base = summary["identification"][a]
            lines.append(f"| {a} | {o['alpha2']:.4g} | {o['alpha2'] / base['alpha2']:.3g} | "
                         f"{100 * o['fit_ratio']:.1f} % |")
        lines.append("")
    lines.append("## Controllers designed from the identified models\n")
    d = summary["design"]
    for a, g in d["pi"].items():
        lines.append(f"- PI, {a}: kp = {g['kp']:.4g}, ki = {g['ki']:.4g} 1/s "
                     f"({g['rule']}), dead zone {g['dead_zone_um']:g} um (one encoder count).")
    rm = d["rm"]
    lines.append(f"- RM: order 2, discretisation {rm['discretization']}; wn = 320 (paper) and "
                 f"wn = {rm['omega_n_best']:g} (best of the scan); also Tustin at wn = 320.")
    lines.append(f"- Scan score: {rm['scan_score']}.\n")
    lines.append("| omega_n | score [um] | linear [um] | sine [um] | largest closed-loop |z| |")
    lines.append("|---|---|---|---|---|")
    for s in rm["scan"]:
        lines.append(f"| {s['omega_n']:g} | {f3(s['score_um'])} | "
                     f"{f3(s['linear_tracking_max_abs_error_um'])} | "
                     f"{f3(s['sine_tracking_max_abs_error_um'])} | "
                     f"{f3(s['max_pole_magnitude'])} |")
    lines += fig("scan.png")
    lines.append("\n## Results beside the paper (x axis; circle: both axes)\n")
    sd = summary.get("seeds", {})
    if sd.get("count", 1) > 1:
        lines.append(f"Each cell: the median over {sd['count']} runs [min, max]: the nominal "
                     f"one and {sd['count'] - 1} variants, each designed from alpha1 and alpha2 "
                     f"moved by a uniform +-{100 * sd['alpha_spread']:g} % and read through "
                     f"{1000 * sd['noise_um']:g} nm of encoder noise (its own seed). The "
                     "discussion judges the medians.\n")
    best = rm["omega_n_best"]
    shown = distinct_controllers(summary)  # rm_best is rm's own run when best wn is 320
    heads = {"pi": "PI", "rm": "RM eq. 12, wn 320" + (" (also the best)" if "rm_best" not in
                                                       shown else ""),
             "rm_best": f"RM eq. 12, wn {best:g}", "rm_tustin": "RM Tustin, wn 320"}
    lines.append("| test | metric | paper PI | paper RM | "
                 + " | ".join(heads[c] for c in shown) + " |")
    lines.append("|---|---|---|---|" + "---|" * len(shown))
    for test, metric, ppi, prm, vals in results_rows(summary):
        cells = " | ".join(spread_cell(*v) for c, v in zip(CTRLS, vals, strict=True)
                           if c in shown)
        lines.append(f"| {test} | {metric} | {ppi} | {prm} | {cells} |")
    if "rm_best" not in shown:
        lines.append(f"\nThe scan's best wn is the paper's {best:g}: RM at the best wn is the "
                     "same run, shown once.")
    lines += fig("linear.png", "sine.png", "step.png", "circle.png")
    lines += reference_section(summary, shown, heads)
    lines += claims_section(summary)
    lines += pi_study_section(summary)
    lines.append("\n## Friction and fine positioning\n")
    fr = summary.get("friction")
    if fr:
        lines.append(f"Guide contacts: {friction_label(summary)} (main slide friction "
                     f"{fr['main_friction_n']:g} N; the rigid dead band F/k of a fine move "
                     f"from rest is {f3(fr['rigid_dead_band_um'])} um). A fine move from rest "
                     "(feed PZT alone, clamp engaged), x axis:\n")
        lines.append("| commanded [um] | slide moved [um] | made |")
        lines.append("|---|---|---|")
        for f in summary.get("fine_positioning", []):
            lines.append(f"| {f['commanded_um']:g} | {f3(f['moved_um'])} | "
                         f"{100 * f['made_fraction']:.0f} % |")
        lines.append("")
    if compared:
        lines += compare_section(summary, compared)
    lines.append("\n## Discussion\n")
    for para in discussion(summary):
        lines.append(f"- {para}")
    rest = fig.rest(lines)  # figures no claim above points to (none in a reproduce run's set)
    if rest:
        lines.append("\n## Other figures\n")
        lines += [f"![{name}]({name})" for name in rest]
    return "\n".join(lines) + "\n"
