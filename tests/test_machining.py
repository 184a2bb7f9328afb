"""Machining: the force model's limits, the surface generator against theory, R1, the command."""

import json
import math

import numpy as np
import pytest
from helpers import microlathe

from controllers import ReferenceModel, WithRejection, sampled_plant
from controllers.discrete import DirectForm
from microlathe_sim import MicrolatheError
from microlathe_sim.experiments.cutting import machine_program
from microlathe_sim.machining import CuttingModel, Surface, surface_metrics


def test_force_model_limits():
    m = CuttingModel()
    assert m.forces_n(0.0, 1.0) == (0.0, 0.0, 0.0)  # no chip, no force
    linear = CuttingModel(size_exponent=0.0)  # no size effect: force proportional to area
    f1, f2 = linear.forces_n(10.0, 1.0)[0], linear.forces_n(20.0, 2.0)[0]
    assert f2 == pytest.approx(2 * f1)
    assert f1 == pytest.approx(800.0 * 10.0 * 1e-6)  # Kc [N/mm^2] x area [mm^2]
    # the size effect: a thinner chip costs more energy per volume, up to the cap
    assert m.specific_energy_n_mm2(0.5) > m.specific_energy_n_mm2(5.0) > 800.0
    assert m.specific_energy_n_mm2(1e-6) == m.kc_max_n_mm2
    fc, ft, ff = m.forces_n(10.0, 1.0)
    assert ft == pytest.approx(0.7 * fc) and ff == pytest.approx(0.3 * fc)


def _ideal_turning(feed_um, nose_um, revs=40, depth_um=5.0, n_theta=360, da=0.02):
    """An ideal tool path: constant radius, continuous feed per revolution."""
    s = Surface(0.0, da, int((revs * feed_um + 2 * nose_um) / da), n_theta=n_theta,
                r0_um=1000.0)
    steps = revs * n_theta * 2
    th = np.linspace(0, revs * 2 * math.pi, steps)
    a = -nose_um + feed_um * th / (2 * math.pi)
    s.cut(th, a, np.full(steps, 1000.0 - depth_um), nose_um)
    nominal = np.full(s.n_a, 1000.0 - depth_um)
    return s, nominal, (a.min(), a.max())


@pytest.mark.slow
def test_surface_recovers_the_feed_mark_roughness_f2_over_8r():
    f, r = 4.0, 50.0
    s, nominal, rng = _ideal_turning(f, r, revs=80)  # a 170 um traverse: two half cut-offs off
    # lambda_s 0.25 um: the 4 um marks are below the standard 2.5 um stylus filter's reach
    m = surface_metrics(s, nominal, rng, margin_um=r, lambda_s_um=0.25)
    assert m.rz_um == pytest.approx(f * f / (8 * r), rel=0.05)  # 40 nm
    # the marks are (nearly) parabolic arcs: Ra = 4 Rt / (9 sqrt 3)
    assert m.ra_um == pytest.approx(4 * f * f / (8 * r) / (9 * math.sqrt(3)), rel=0.05)
    # a helical groove: every cross-section sees the whole mark once per revolution, so its
    # roundness spectrum is the parabolic cusp's Fourier series, f^2 / (2 pi^2 r k^2) at UPR k
    # (UPR 1, the eccentricity, goes into the LSCI); 5 %: the grid's 1 degree and 0.02 um
    for k in range(2, 6):
        assert m.harmonics_um[k] == pytest.approx(f * f / (2 * math.pi ** 2 * r * k * k),
                                                  rel=0.05)


def test_roundness_of_a_perfect_circle_path_is_zero():
    s = Surface(0.0, 0.05, 2000, n_theta=360, r0_um=1000.0)
    th = np.linspace(0, 4 * math.pi, 4000)
    s.cut(th, np.full(th.size, 50.0), np.full(th.size, 995.0), 100.0)
    m = surface_metrics(s, np.where(np.abs(s.a_um - 50) < 100,
                                    np.minimum(1000, 995 + 100 - np.sqrt(np.maximum(
                                        100 ** 2 - (s.a_um - 50) ** 2, 0))), 1000),
                        (-40.0, 140.0), margin_um=0.0)
    assert m.roundness_max_um < 1e-9
    assert abs(m.diameter_error_um) < 1e-9


def test_r1_rejects_a_known_disturbance_on_the_linear_plant():
    """Y = G (U + P): G1 = G, so R1 = G1/G = 1 cancels a known input disturbance."""
    d = 0.005
    num, den = sampled_plant(alpha1=6.67e-6, alpha2=0.0033, period_s=d)
    rng = np.random.default_rng(0)
    p = np.repeat(rng.normal(0, 0.3, 40), 10)  # a piecewise-constant, known disturbance

    def run(ctl):
        plant = DirectForm(num[1:], den)
        ctl.reset()
        y, err = 0.0, []
        for k in range(p.size):
            ref = 0.0  # regulation: all of the error is the disturbance's
            err.append(ref - y)
            u = ctl.update(ref, y)
            y = plant.step(u + p[k])
        return np.array(err[50:])

    rm = ReferenceModel(discretization="tustin", warn=False)
    without = run(rm)
    with_r1 = run(WithRejection(ReferenceModel(discretization="tustin", warn=False), 1.0,
                                schedule=p))
    assert np.sqrt(np.mean(without ** 2)) > 0.1  # the disturbance moves the output
    assert np.sqrt(np.mean(with_r1 ** 2)) < 1e-9 * np.sqrt(np.mean(without ** 2)) + 1e-12


PASS = """G18 G21 G90 G94
M3 S15000
G4 P0.12
G0 X{x}
G1 Z-0.15 F15
G0 X1.005
M5
M30
"""
"""A finishing pass in lathe coordinates: X the radius from the spindle axis (the pin's is 1
mm), Z from the pin's face; the tool starts at X1.005 Z0.1."""


@pytest.mark.slow
def test_machine_command_writes_metrics_and_figures(tmp_path):
    prog = tmp_path / "pass.ngc"
    prog.write_text(PASS.format(x="0.995"))
    out = microlathe("machine", "--program", str(prog), "--controller", "rm", "--set",
                     "rm.discretization=tustin", "--out", str(tmp_path / "o"), "--json",
                     "--rrd", str(tmp_path / "cut.rrd"), "--error-sources", "none")
    m = json.loads(out.stdout)
    for key in ("ra_um", "rz_um", "roundness_um", "diameter_error_um", "max_cutting_force_n"):
        assert np.isfinite(m[key]), key
    # a 5 um deep, 1 um/rev cut: the main force lies between Kc(1 um) x 5 um^2 = 0.009 N and
    # the 8000 N/mm^2 cap x 5 um^2 = 0.04 N (measured 0.026 N); the resultant adds thrust 0.7
    # and feed 0.3 of it: at most 1.26 x 0.04 N
    assert 0.009 < m["max_main_force_n"] < 0.04
    assert m["max_main_force_n"] < m["max_cutting_force_n"] < 1.26 * 0.04
    # roughness: Ra above the nose's feed-mark floor (a parabolic scallop of period f on a
    # nose of radius r has Ra = f^2 / (18 sqrt(3) r) = 0.32 nm, Rz = f^2 / (8 r) = 1.25 nm),
    # below the largest contour error of the tool path that made it
    assert 1.0 / (18 * 3 ** 0.5 * 100.0) < m["ra_um"] < m["rz_um"] < m["contour_error_max_um"]
    # the cutting torque slows the spindle: about 9 rad/s (85 rpm), see the torque test
    assert 50.0 < m["spindle_droop_rpm"] < 150.0
    for name in ("machining.json", "profile.png", "roundness.png"):
        assert (tmp_path / "o" / name).stat().st_size > 500
    # anyone can recompute the figures from the files: the profiles and sections as written
    from microlathe_sim.machining.metrology import profile_parameters, roundness_parameters

    prof = np.loadtxt(tmp_path / "o" / "profile.csv", delimiter=",", skiprows=1)
    assert (tmp_path / "o" / "profile.csv").read_text().startswith("angle_deg,z_mm,deviation_um")
    ras = []
    for ang in np.unique(prof[:, 0]):
        rows = prof[prof[:, 0] == ang]
        assert np.all(rows[:, 1] <= 0)  # Z as ISO 841: 0 at the face, negative towards the chuck
        dz_um = 1000 * abs(rows[1, 1] - rows[0, 1])
        ras.append(profile_parameters(rows[:, 2], dz_um, lambda_c_um=1000 * m["lambda_c_mm"]).ra_um)
    assert len(ras) == 8 and np.mean(ras) == pytest.approx(m["ra_um"], rel=1e-4)
    rnd = np.loadtxt(tmp_path / "o" / "roundness.csv", delimiter=",", skiprows=1)
    ront = [roundness_parameters(rnd[rnd[:, 0] == z, 2], upr=m["roundness_upr"]).ront_um
            for z in np.unique(rnd[:, 0])]
    assert np.median(ront) == pytest.approx(m["roundness_um"], rel=1e-4)
    import rerun.chunk as rc

    ents = {ch.entity_path for ch in rc.RrdReader(str(tmp_path / "cut.rrd")).store().stream()}
    assert {"/run/scene/spindle/machined_surface", "/run/scene/spindle/form_surface",
            "/run/scene/spindle/roughness_surface"} <= ents
    reader = rc.RrdReader(str(tmp_path / "cut.rrd"))  # the form and roughness skins hidden
    hidden = {str(ch.entity_path).split("/overrides", 1)[1].removesuffix("/visualizers")
              for e in reader.blueprints() for ch in reader.store(store=e).stream()
              if "EntityBehavior:visible" in ch.to_record_batch().schema.names
              and ch.to_record_batch().column("EntityBehavior:visible").to_pylist() == [[False]]}
    assert hidden == {"/run/scene/spindle/form_surface", "/run/scene/spindle/roughness_surface"}
    assert {"/run/cutting/main_force_n", "/run/cutting/thrust_force_n"} <= ents


def test_lathe_zero_is_the_spindle_axis_and_the_pins_face_of_the_model(machine):
    """The default G54 (nc.LATHE_ZERO_MM) puts X0 Z0 at the spindle axis and the pin's face:
    seen from the MJCF's geometry, the tool at the start pose is 1.005 mm from the axis and
    0.1 mm beyond the free end."""
    from microlathe_sim import nc
    from microlathe_sim.machining import Cutting

    probe = Cutting(machine, Surface(0.0, 1.0, 1, 1))
    assert probe.r_stock_um == pytest.approx(1000.0)  # the 2 mm pin
    assert probe.r0_tool_um == pytest.approx(-1000 * nc.LATHE_ZERO_MM[0], abs=1e-6)
    assert -probe.a0_tool_um == pytest.approx(-1000 * nc.LATHE_ZERO_MM[1], abs=1e-6)


@pytest.mark.slow
def test_a_pass_in_lathe_coordinates_cuts_its_programmed_radius(machine, tmp_path):
    """X0.995 is a radius: the pass leaves the pin at 995 um from the spindle axis (the stock's
    1000 um is the MJCF's), the error left being the servo's. Z-0.15 ends it 150 um from the
    face: past the nose's reach beyond that (sqrt(2 r d) = 32 um for the 100 um nose 5 um
    deep) the stock is untouched. PI holds the x slide on its reference under the thrust (RM
    at eq. 12's wn 320 is linearly unstable and its depth under the cut wanders by a micrometre
    between physics changes: docs/machining/MACHINING.md compares the two)."""
    prog = tmp_path / "pass.ngc"
    prog.write_text(PASS.format(x="0.995"))
    cut = machine_program(prog, "pi", machine=machine)
    a, r = cut.surface.a_um, cut.surface.r
    steady = (a > 40) & (a < 110)  # away from the plunge and the end of the pass
    assert steady.sum() > 100
    err = abs(float(np.mean(r[:, steady])) - 995.0)
    # measured 0.021 um. 0.25 um = 4 encoder counts: PI settles within its one-count dead zone
    # at each sample; a wrong zero or a reversed axis would miss the 5 um depth by 5 um or more
    assert err < 0.25, err
    beyond = a > 150 + np.sqrt(2 * 100 * 5) + 5
    assert beyond.any() and np.all(r[:, beyond] == pytest.approx(1000.0))
    assert np.all(r[:, (a > 0) & (a < 110)] < 999.0)  # cut from the face on


@pytest.mark.slow
def test_deeper_cut_makes_more_force(machine, tmp_path):
    prog_a, prog_b = tmp_path / "a.ngc", tmp_path / "b.ngc"
    prog_a.write_text(PASS.format(x="0.997"))  # 3 um deep (the pin: 1 mm radius)
    prog_b.write_text(PASS.format(x="0.990"))  # 10 um deep
    a = machine_program(prog_a, "pi", machine=machine)
    b = machine_program(prog_b, "pi", machine=machine)
    # the chip's width is the depth and its thickness the feed, the same in both: the main
    # force while cutting grows with the depth, nominally 10 / 3. The real depths differ from
    # the nominal ones by the slides' following error (about 2.5 um of contour error here):
    # measured median force ratio 2.0 (2.7 with rigid contacts), so 1.6 is the bound; the
    # peaks include the plunge
    ratio = b.metrics["median_main_force_n"] / a.metrics["median_main_force_n"]
    assert ratio > 1.6, ratio
    assert b.metrics["max_main_force_n"] > a.metrics["max_main_force_n"]


@pytest.mark.parametrize("text, needle", [
    (PASS.format(x="0.975"), ":5: the cut is 2"),
    (PASS.format(x="0.995").replace("M3 S15000", "M5"),
     ":5: the tool engages the workpiece while the spindle"),
])
def test_impossible_cuts_are_refused(machine, tmp_path, text, needle):
    prog = tmp_path / "bad.ngc"
    prog.write_text(text)
    with pytest.raises(MicrolatheError, match=needle):
        machine_program(prog, "pi", machine=machine)


def test_the_chuck_is_refused(machine, tmp_path):
    """The slides' travel keeps this pin's chuck out of reach; a shorter stick-out is not."""
    from microlathe_sim import nc
    from microlathe_sim.machining import Cutting, check_program

    prog = nc.parse(PASS.format(x="0.995"), "chuck.ngc")
    motion = nc.plan(prog)
    cutting = Cutting(machine, Surface(0.0, 1.0, 10))
    check_program(prog, motion, cutting)  # the 5 mm stick-out: fine
    cutting.stickout_um = 200.0  # a pin sticking out 0.2 mm: the pass runs into the chuck
    with pytest.raises(MicrolatheError, match=r"chuck\.ngc:5: the tool would reach the chuck"):
        check_program(prog, motion, cutting)


KT = KE = 3.82e-3  # spindle motor torque and back-EMF constants (model/README.md) [N m/A, V s]
R_OHM = 7.5  # winding resistance [ohm]


@pytest.mark.parametrize("spindle", ["M3", "M4"])
@pytest.mark.slow
def test_cutting_torque_slows_the_spindle_by_the_motors_torque_speed_line(machine, tmp_path,
                                                                         spindle):
    """The cutting forces reach MuJoCo: over a steady cut, the spindle runs slower than in the
    same cut with the forces zeroed by mean torque / (Kt Ke / R), the d.c. motor's
    torque-speed line (the rotor has no other damping). The torque is main force x tool radius,
    from the cut's own force history. Turning backwards (M4) the cut slows it just the same
    (it used to speed a reversed spindle up)."""
    prog = tmp_path / "pass.ngc"
    prog.write_text(PASS.format(x="0.995").replace("M3 S", f"{spindle} S"))
    turning = 1.0 if spindle == "M3" else -1.0
    cut = machine_program(prog, "pi", machine=machine)
    free = machine_program(prog, "pi", machine=machine,
                           model=CuttingModel(kc_ref_n_mm2=0.0, kc_max_n_mm2=0.0))
    h, h0 = cut.forces, free.forces
    assert np.max(h0["main_force_n"]) == 0.0
    engaged = np.flatnonzero(h["chip_area_um2"] > 0)
    t0, t1 = h["time_s"][engaged[0]], h["time_s"][engaged[-1]]
    # the second half of the cut: 20 motor time constants (26 ms) after engagement
    t = h["time_s"]
    assert np.array_equal(t, h0["time_s"])
    late = (t[:-1] > 0.5 * (t0 + t1)) & (t[1:] < t1)
    # the force computed over chunk k acts during chunk k+1, from t_k to t_k+1 (chunks are
    # 0.2 to 0.63 ms long: the mean must be weighted by time)
    torque = (h["main_force_n"] * h["tool_radius_um"] * 1e-6)[:-1][late]
    dt = np.diff(t)[late]
    predicted_rad_s = np.sum(torque * dt) / np.sum(dt) / (KT * KE / R_OHM)
    droop = turning * (h0["spindle_speed_rad_s"] - h["spindle_speed_rad_s"])[1:][late]
    assert np.all(turning * h["spindle_speed_rad_s"][1:][late] > 1000.0)  # turning that way
    droop_rad_s = np.sum(droop * dt) / np.sum(dt)
    assert predicted_rad_s > 1.0  # a real load: about 9 rad/s (85 rpm)
    # 2 %: the speed is sampled at chunk ends while the torque steps between them; measured
    # 0.5 % apart
    assert droop_rad_s == pytest.approx(predicted_rad_s, rel=0.02)
    # the steady main force: chip area = feed per revolution x depth = 1 um x 5 um (F15 mm/min
    # at 15,000 rpm, X 10 um from a start 5 um off the surface); the chip is at most 1 um
    # thick, so Kc lies between Kc(1 um) = 800 x 10^0.35 = 1791 N/mm^2 and the 8000 cap
    fc = np.sum(h["main_force_n"][:-1][late] * dt) / np.sum(dt)
    area_mm2 = 1.0 * 5.0 * 1e-6
    assert 800 * 10 ** 0.35 * area_mm2 < fc < 8000 * area_mm2


def test_the_chips_torque_reaches_mujoco_within_a_few_cycles(machine):
    """The fast tier's guard of the test above: a chip 3 um deep (a surface 3 um proud of the
    tool's start pose), the spindle coasting from 100 rad/s with its motor at 0 V, 20 ms in the
    servo loop, the slides idle. Against the same 20 ms without the cut, MuJoCo's spindle ends
    slower by what Newton's law gives: main force x tool radius (the cut's own force history)
    over the spindle's inertia (MuJoCo's mass matrix), less the back-EMF braking Kt Ke / R of
    the motor's shorted windings."""
    import mujoco

    from microlathe_sim import RunConfig, ServoLoop
    from microlathe_sim.machining import Cutting

    m, dof = machine.model, machine.spindle_dof
    start = Cutting(machine, Surface(0.0, 1.0, 1, 1))  # where the tool starts
    surface = Surface(a0_um=start.a0_tool_um - 100.0, da_um=1.0, n_a=201,
                      r0_um=start.r0_tool_um + 3.0)

    def coast(process):
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        d.qvel[dof] = 100.0  # a revolution takes 63 ms: the tool meets fresh stock throughout
        ServoLoop(machine, RunConfig(duration_s=0.02, spindle_voltage_v=0.0)).run(
            {}, data=d, process=process)
        return d

    cut = Cutting(machine, surface)
    free, cutting = coast(None), coast(cut)
    h = cut.history()
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, cutting, full)
    inertia, braking = full[dof, dof], KT * KE / R_OHM
    # the force computed at the end of chunk k acts during chunk k + 1:
    # d(dw)/dt = (torque - braking dw) / inertia, exact for a torque constant over the chunk
    t = h["time_s"]
    torque = -h["main_force_n"] * h["tool_radius_um"] * 1e-6
    predicted = 0.0
    for k in range(1, t.size):
        decay = math.exp(-(t[k] - t[k - 1]) * braking / inertia)
        predicted = predicted * decay + torque[k - 1] / braking * (1 - decay)
    assert t[-1] == pytest.approx(0.02) and np.median(h["main_force_n"]) > 0.05
    assert predicted < -10.0  # measured -36 rad/s
    assert cutting.qvel[dof] - free.qvel[dof] == pytest.approx(predicted, rel=1e-3)


def test_roughness_removes_each_profiles_own_mean():
    """Ra and Rz are per profile (each generatrix its own mean line), then averaged: an
    out-of-round part with the same sine roughness along every generatrix has the sine's
    Ra = 2A/pi and Rz = 2A, whatever the offsets between the profiles. The offsets' once per
    revolution is an eccentricity (the LSCI takes it); their twice per revolution is
    roundness: RONt = 2 x 0.3 um x the filter's transmission at UPR 2 (15 UPR for the 36
    points: 0.9809)."""
    wavelength = 10.0  # um
    s = Surface(0.0, 0.01, 20001, n_theta=36, r0_um=1000.0)
    a = s.a_um
    th = np.linspace(0, 2 * np.pi, s.n_theta, endpoint=False)
    offset = 0.5 * np.cos(th) + 0.3 * np.cos(2 * th)  # runout and an oval between profiles
    amp = 0.05 + 0.02 * np.sin(th)  # and a roughness that differs from profile to profile
    s.r = 1000.0 + offset[:, None] + amp[:, None] * np.sin(2 * np.pi * a / wavelength)[None, :]
    m = surface_metrics(s, np.full(s.n_a, 1000.0), (0.0, 200.0), margin_um=0.0,
                        lambda_s_um=0.25, generatrices=36, upr=15)
    # the evaluation keeps whole wavelengths up to one grid step: 2e-3 relative
    assert m.ra_um == pytest.approx(np.mean(2 * amp / np.pi), rel=2e-3)
    assert m.rz_um == pytest.approx(np.mean(2 * amp), rel=2e-3)
    t2 = math.exp(-math.pi * (math.sqrt(math.log(2) / math.pi) * 2 / 15) ** 2)
    # the roughness rides on the oval in a section, so RONt is 2 x 0.3 x t2 plus up to the
    # section's share of the sine (at most 2 x 0.07 um at a crest; 0.2 um tolerance)
    assert m.eccentricity_um == pytest.approx(0.5, abs=0.08)
    assert 0.6 * t2 - 0.01 < m.roundness_um < 0.6 * t2 + 0.15


@pytest.mark.slow
def test_machine_compare_writes_its_table_from_the_runs_numbers(tmp_path):
    prog = tmp_path / "pass.ngc"
    prog.write_text(PASS.format(x="0.995"))
    # the fast preset (rigid contacts, 10 us): the table's numbers are the runs' whatever the
    # physics
    out = microlathe("machine", "--program", str(prog), "--compare", "--out",
                     str(tmp_path / "o"), "--json", "--set", "sim.preset=fast")
    result = json.loads(out.stdout)
    # the six cuts share their controllers: each warning (RM's linear instability) once
    warned = [line for line in out.stderr.splitlines() if "warning:" in line]
    assert warned and len(warned) == len(set(warned)), out.stderr
    runs = result["controllers"]
    assert set(runs) == {"pi", "rm", "rm_r1"}
    assert set(result["error_sources"]) == {"none", "spindle", "compliance", "edge", "all"}
    assert result["error_sources"]["all"] == runs["rm"]  # the same cut, run once
    assert result["error_sources"]["none"]["error_sources"] == []
    text = (tmp_path / "o" / "MACHINING.md").read_text()
    head, report = text.split("## Controllers", 1)
    keys = {"Ra [um]": "ra_um", "roundness RONt, median section [um]": "roundness_um",
            "max cutting force [N]": "max_cutting_force_n",
            "diameter error [um]": "diameter_error_um"}
    seen = set()
    for line in report.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] in keys:
            key = keys[cells[0]]
            digits = 3 if key == "max_cutting_force_n" else 4  # forces to the mN, um to 0.1 nm
            assert cells[2:] == [f"{runs[c][key]:.{digits}f}" for c in ("pi", "rm", "rm_r1")], key
            seen.add(key)
    assert seen == set(keys.values())
    # each cut's figures inline, and the error sources' profiles on one axis, beside it
    for folder in ("pi", "rm", "sources/none", "sources/all"):
        assert f"]({folder}/profile.png)" in text and (tmp_path / "o" / folder /
                                                       "profile.png").exists()
    assert "](profiles_sources.png)" in head and (tmp_path / "o" / "profiles_sources.png").exists()
    # the sentences follow the numbers: the force ratio and R1's largest change are computed
    f = max(r["max_cutting_force_n"] for r in runs.values())
    assert f"Cutting forces peak at {f:.3f} N" in report
    assert f"{1.2 / f:.0f} times below" in report
    # each cut wrote its own files
    for c in runs:
        assert json.loads((tmp_path / "o" / c / "machining.json").read_text())["ra_um"] == \
            pytest.approx(runs[c]["ra_um"], rel=1e-12)
    # the sources' table holds their runs' numbers, and its sentences follow them
    src = result["error_sources"]
    row = next(line for line in head.splitlines() if line.startswith("| Rz [um]"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    from microlathe_sim.output.machining import UNDEFINED_RZ

    # Rz from whole sampling lengths only: this short cut has none, so it is undefined, with
    # the reason, never the traverse's peak to valley printed as an Rz
    assert cells[2:] == [f"{src[n]['rz_um']:.4f}" if src[n]["sampling_lengths"] else
                         UNDEFINED_RZ for n in ("none", "spindle", "compliance", "edge", "all")]
    gain = {n: src[n]["roundness_um"] - src["none"]["roundness_um"]
            for n in ("spindle", "compliance", "edge")}
    top = max(gain, key=gain.get)
    assert f"the largest share is `{top}`'s (+{gain[top]:.4f} um alone" in head


class _Push:
    """A known, constant force on the z slide (a stand-in for a measured cutting force)."""

    chunks_per_phase = 1

    def __init__(self, machine, force_n):
        self.dof, self.force_n = machine.axis["z"].main_dof, force_n

    def before(self, m, d):
        d.qfrc_applied[self.dof] = self.force_n

    def after(self, m, d):
        pass

    def end(self, m, d):
        d.qfrc_applied[self.dof] = 0.0


@pytest.mark.slow
def test_r1_rejects_a_known_force_on_the_machine():
    """Rigid guide contacts (pre-sliding off: the force balance below is theirs). A force F on
    the stepping z slide changes every step by F/k (the feed PZT's compliance at the clamp's
    release): an input disturbance of F / (k g s) commands, g the drive's gain in um per unit
    u and s = 1.03 the step's slope in the swing (model/README.md). RM has no integrator
    (R(1) = wn alpha2 / 1.4), so on a ramp the mean error moves by that disturbance / R(1). R1
    (eq. 4, the gain alpha2 / (k D) that ``machine --controller rm_r1`` uses), fed with the
    known force, must remove most of the shift."""
    from microlathe_sim import Machine, MachineParams, RunConfig, ServoLoop
    from microlathe_sim.experiments import TRAJECTORIES, make_controller

    # the fast preset: rigid contacts at 10 us (the force balance does not depend on the step);
    # the threshold sequence: every cycle of the ramp a step (the smooth sequence makes most
    # of them fine moves, clamp engaged, which do not feel the force: measured a tenth of it)
    machine = Machine.load(params=MachineParams(preset="fast"))
    assert machine.design.guide_presliding_m == 0
    cfg = RunConfig(duration_s=2.5, drive_sequence="threshold").resolve(machine)
    ref = TRAJECTORIES["linear"].references("z")
    k_um = machine.design.pzt_stiffness_n_per_m * 1e-6  # N/um

    def ramp_means(force_n, r1):
        rm = make_controller("rm", machine, cfg, {"discretization": "tustin"})
        ctl = rm if not r1 else WithRejection(
            rm, rm.alpha2 / (k_um * cfg.servo_period_s), schedule=np.full(501, force_n))
        res = ServoLoop(machine, cfg).run({"z": ctl}, references=ref,
                                          process=_Push(machine, force_n))
        t, e = res.time_s, res.axes["z"].error_um
        # the forward and the reverse ramp, settled, away from the start and the reversal
        return np.array([np.mean(e[(t > 0.3) & (t < 1.2)]), np.mean(e[(t > 1.5) & (t < 2.4)])])

    base = ramp_means(0.0, False)
    force = 0.6  # N: half the 1.2 N of guide friction, so the clamped slide still holds
    without = np.concatenate([ramp_means(f, False) - base for f in (force, -force)])
    with_r1 = np.concatenate([ramp_means(f, True) - base for f in (force, -force)])
    rm = ReferenceModel(discretization="tustin", warn=False)
    num, den = rm.tf()
    predicted = force / k_um / (cfg.gain_um("z") * 1.03) / (np.sum(num) / np.sum(den))
    # 30 %: fine-mode cycles (clamp engaged) do not feel the force, the rest does
    assert np.mean(np.abs(without)) == pytest.approx(predicted, rel=0.30)
    assert np.all(np.sign(without) == [-1, -1, 1, 1])  # a push in +z: the slide runs ahead
    # R1 removes most of it (measured: 66 % on average, 42 % at worst on the reverse ramp)
    assert np.mean(np.abs(with_r1)) < 0.5 * np.mean(np.abs(without))
    assert np.all(np.abs(with_r1) < 0.8 * np.abs(without))


def test_surface_metrics_report_the_evaluated_length_and_a_known_oversize():
    """A uniformly oversize surface: the diameter error is twice the radial excess, roundness
    0; the evaluation leaves out the margin at both ends of the cut."""
    s = Surface(0.0, 0.1, 2001, n_theta=36, r0_um=1000.0)
    s.r[:] = 1000.25
    m = surface_metrics(s, np.full(s.n_a, 1000.0), (20.0, 180.0), margin_um=10.0, upr=15)
    assert m.diameter_error_um == pytest.approx(0.5, rel=1e-12)
    assert m.roundness_um == pytest.approx(0.0, abs=1e-12) and m.ra_um == pytest.approx(0.0)
    assert (m.evaluated_from_um, m.evaluated_to_um) == pytest.approx((30.0, 170.0))


def test_a_cut_too_short_to_evaluate_is_refused():
    s = Surface(0.0, 0.1, 100, n_theta=36, r0_um=1000.0)
    with pytest.raises(MicrolatheError, match="too short"):
        surface_metrics(s, np.full(s.n_a, 1000.0), (2.0, 4.0), margin_um=1.5)


def _metrics(**kw):
    base = {"ra_um": 0.03, "rq_um": 0.04, "rz_um": 0.15, "wa_um": 0.04, "wt_um": 0.14,
            "roundness_um": 0.2, "roundness_max_um": 0.25, "eccentricity_um": 0.01,
            "diameter_error_um": -2.0, "max_cutting_force_n": 0.1, "spindle_droop_rpm": 60.0,
            "contour_error_max_um": 1.4, "nose_radius_um": 100.0, "lambda_c_mm": 0.08,
            "lambda_s_um": 2.5, "evaluation_length_mm": 0.22, "standard_length": False,
            "sampling_lengths": 2, "roundness_upr": 50, "slide_friction_n": 1.2,
            "error_sources": [], "toolpost_stiffness_n_per_um": 1.0}
    return {**base, **kw}


@pytest.mark.parametrize("rz, needle", [
    # sources that do not add: one alone above all together
    ({"none": 0.15, "spindle": 0.30, "compliance": 0.16, "edge": 0.15, "all": 0.20},
     "more than all sources together, +0.0500 um: they do not add"),
    # all together below none
    ({"none": 0.15, "spindle": 0.20, "compliance": 0.15, "edge": 0.15, "all": 0.14},
     "but all sources together do not raise it"),
    # one alone beyond the paper, their sum below it
    ({"none": 0.15, "spindle": 2.0, "compliance": 0.15, "edge": 0.15, "all": 1.2},
     "alone would reach the paper's 1.5 um"),
    # close to the paper: a ratio with a decimal, not "1 times"
    ({"none": 0.15, "spindle": 1.2, "compliance": 0.15, "edge": 0.15, "all": 1.2},
     "1.2 times finer than the paper's 1.5 um"),
])
def test_machining_report_sentences_follow_odd_numbers(rz, needle):
    from microlathe_sim.output.machining import compare_report

    sources = {n: _metrics(rz_um=v) for n, v in rz.items()}
    report = compare_report({"rm": _metrics()}, "p.ngc", sources=sources)
    import re

    assert needle in report
    assert " 1 times" not in report  # a ratio near 1 keeps its decimal
    assert all(int(p) <= 100 for p in re.findall(r"(\d+) % of all sources", report))


def test_the_form_skin_is_the_taper_and_the_roughness_skin_the_feed_marks():
    """A planted texture: a taper of 1 um over the 2 mm length plus feed marks of 0.2 um at a
    10 um feed. The form skin (lambda_c 0.08 mm: a sine of 10 um keeps exp(-pi (alpha 80 /
    10)^2) ~ 1e-30 of its amplitude) is the taper, the roughness skin the marks; the ends,
    half a cut-off, are the Gaussian filter's own and left out."""
    from types import SimpleNamespace

    from microlathe_sim.output.recording import form_skin

    a = np.arange(0.0, 2000.0, 1.0)  # axial positions [um]
    surface = SimpleNamespace(a_um=a, da_um=1.0)
    cut = SimpleNamespace(surface=surface, metrics={"lambda_c_mm": 0.08})
    taper = 1e-3 * (a - a.mean()) / 2.0  # 1 um over the length, zero mean
    marks = 0.1 * np.sin(2 * np.pi * a / 10.0)
    texture = np.tile(taper + marks, (4, 1))
    form, h, k = form_skin(cut, np.arange(a.size), texture)
    inner = slice(40, -40)  # half the 80 um cut-off at each end
    # the taper passes a Gaussian filter unchanged (a line), the marks are gone: 1 nm
    assert np.max(np.abs(form[:, inner] - taper[inner])) < 1e-3
    assert np.max(np.abs((texture - form)[:, inner] - marks[inner])) < 1e-3
    assert h == pytest.approx(0.5 * 0.98, rel=0.02)  # half the taper's 1-99 % span
    assert k * h == pytest.approx(5.0, rel=0.6)  # a 1-2-5 factor shows h as about 5 um


@pytest.mark.parametrize("n, dx_um, cutoff_um", [
    pytest.param(20001, 0.01, 800.0, marks=pytest.mark.slow),  # the oracle's sum: seconds
    (3000, 1.0, 2500.0), (5000, 0.1, 80.0)])
def test_the_mean_line_is_scipys_gaussian_filter_also_by_fft(n, dx_um, cutoff_um):
    """The long kernels (0.8 mm at 10 nm: 3e5 weights; a kernel longer than the profile) are
    convolved by FFT; the oracle is scipy.ndimage.gaussian_filter1d summed point by point, its
    sigma from ISO 16610-21's s(x) (alpha lambda_c / sqrt(2 pi)). Rounding only: 1e-12 um on
    profiles of about 1 um."""
    from scipy.ndimage import gaussian_filter1d

    from microlathe_sim.machining.metrology import gaussian_mean_line

    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(size=(2, n)), axis=-1) * 1e-2 + rng.normal(size=(2, n)) * 0.05
    sigma = math.sqrt(math.log(2) / math.pi) * cutoff_um / math.sqrt(2 * math.pi) / dx_um
    expected = gaussian_filter1d(y, sigma, mode="nearest", truncate=6.0)
    np.testing.assert_allclose(gaussian_mean_line(y, dx_um, cutoff_um), expected, rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(gaussian_mean_line(y[0], dx_um, cutoff_um), expected[0], rtol=0,
                               atol=1e-12)
