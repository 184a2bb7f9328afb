"""Unit tier: hysteresis operator, encoder, drive planning, settings validation."""

import numpy as np
import pytest

from controllers import OpenLoop
from microlathe_sim import MicrolatheError, RunConfig, ServoLoop
from microlathe_sim.machine.drive import FINE, IDLE, STEP, StepFeedDrive
from microlathe_sim.machine.encoder import Encoder
from microlathe_sim.machine.hysteresis import PrandtlIshlinskii


def _loop(model, amplitude, n=200):
    """Drive the model around a symmetric loop; return (v, y) of the second period."""
    model.reset(0.0)
    v = np.concatenate([np.linspace(0, amplitude, n), np.linspace(amplitude, -amplitude, 2 * n),
                        np.linspace(-amplitude, amplitude, 2 * n),
                        np.linspace(amplitude, -amplitude, 2 * n)])
    y = np.array([model.update(x) for x in v])
    return v[n:], y[n:]


def test_prandtl_ishlinskii_loop_has_the_requested_gain_and_width():
    a = 1.03e-6
    model = PrandtlIshlinskii.for_loop(a, 0.12)
    v, y = _loop(model, a)
    excursion = y.max() - y.min()
    assert excursion == pytest.approx(2 * a, rel=1e-9)
    # width of the loop at v = 0: descending minus ascending branch
    model.update(a)
    down = model.update(0.0)
    model.update(-a)
    up = model.update(0.0)
    assert (down - up) / excursion == pytest.approx(0.12, rel=1e-6)


def test_prandtl_ishlinskii_is_rate_independent_and_wipes_out_minor_loops():
    model = PrandtlIshlinskii.for_loop(1e-6, 0.12)
    # the same end points, reached in one jump or in many small steps, give the same output
    model.reset()
    direct = [model.update(x) for x in (0.8e-6, -0.3e-6, 0.5e-6)]
    model.reset()
    fine = []
    for start, stop in ((0.0, 0.8e-6), (0.8e-6, -0.3e-6), (-0.3e-6, 0.5e-6)):
        for x in np.linspace(start, stop, 37)[1:]:
            last = model.update(x)
        fine.append(last)
    np.testing.assert_allclose(direct, fine, rtol=0, atol=1e-18)
    # a minor loop closes: back at its starting input, the output returns to the same value
    model.reset()
    model.update(1e-6)
    y0 = model.update(0.2e-6)
    model.update(0.5e-6)
    assert model.update(0.2e-6) == pytest.approx(y0, abs=1e-18)  # return-point memory
    model.update(0.6e-6)
    y_back = model.update(0.2e-6)
    assert y_back == pytest.approx(y0, abs=1e-18)


def test_encoder_quantises_to_its_resolution_and_noise_is_seeded():
    enc = Encoder(resolution_um=0.0625)
    xs = np.linspace(-3, 3, 1001)
    read = np.array([enc.read(x) for x in xs])
    assert np.all(np.abs(read - xs) <= 0.0625 / 2 + 1e-12)
    np.testing.assert_allclose(read / 0.0625, np.round(read / 0.0625), atol=1e-9)
    a = Encoder(resolution_um=0.0625, noise_um=0.05, rng=np.random.default_rng(3))
    b = Encoder(resolution_um=0.0625, noise_um=0.05, rng=np.random.default_rng(3))
    ra, rb = [a.read(1.0) for _ in range(200)], [b.read(1.0) for _ in range(200)]
    assert ra == rb and np.std(ra) == pytest.approx(0.05, rel=0.25)
    with pytest.raises(ValueError, match="Generator"):
        Encoder(resolution_um=0.0625, noise_um=0.1)


class _Spy:
    """A controller that notes what it is given and pushes at a steady 0.7."""

    def __init__(self) -> None:
        self.seen: list[float] = []

    def reset(self) -> None:
        self.seen.clear()

    def update(self, reference_um: float, measured_um: float) -> float:
        self.seen.append(measured_um)
        return 0.7


def test_the_controller_gets_the_encoders_counts_not_the_true_position(machine):
    """What the servo loop hands a controller is the encoder's reading: whole counts of the
    paper's 62.5 nm, within half a count of the true position (no noise set), which lies
    between counts as the slide feeds; the run records what the controller got."""
    spy = _Spy()
    tr = ServoLoop(machine, RunConfig(duration_s=0.1)).run({"x": spy}).axes["x"]
    seen = np.array(spy.seen)
    assert seen.size >= 20 and tr.true_um[-1] > 10.0  # it fed
    np.testing.assert_allclose(seen / 0.0625, np.round(seen / 0.0625), atol=1e-9)
    np.testing.assert_array_equal(seen, tr.measured_um[:seen.size])
    off = np.abs(tr.measured_um - tr.true_um)
    assert np.all(off <= 0.0625 / 2 + 1e-9) and off.max() > 0.005


def test_drive_plans_the_four_phase_cycle(machine):
    drive = StepFeedDrive(machine.design, phase_s=1.25e-3, command_gain_um=1.0,
                          fine_threshold_um=0.4, hysteresis=False, sequence="threshold")
    stroke = machine.design.pzt_stroke_m
    p = drive.plan(100.0)  # saturates at the full step
    assert p.mode == STEP and p.move_m == pytest.approx(stroke)
    assert p.clamp == (False, True, True, True)
    assert p.rates_m_s[2] * 1.25e-3 == pytest.approx(stroke)  # push phase: the full swing
    assert p.rates_m_s[1] == 0 and p.rates_m_s[3] == 0
    p = drive.plan(-1.0)  # reverse, 1 um: release to +0.5, push to -0.5
    assert p.mode == STEP and p.rates_m_s[2] * 1.25e-3 == pytest.approx(-1e-6)
    p = drive.plan(0.2)  # below the fine threshold: clamp stays engaged
    assert p.mode == FINE and all(p.clamp) and p.rates_m_s[2] * 1.25e-3 == pytest.approx(0.2e-6)
    assert drive.plan(0.0).mode == IDLE
    # fine moves that would leave the PZT's range re-centre it with a step
    modes = [drive.plan(0.3).mode for _ in range(30)]
    assert FINE in modes and STEP in modes
    with pytest.raises(ValueError, match="finite"):
        drive.plan(float("nan"))


def test_run_settings_are_validated(machine):
    with pytest.raises(MicrolatheError, match="duration_s"):
        RunConfig(duration_s=-1.0)
    with pytest.raises(MicrolatheError, match="servo_period_s"):
        ServoLoop(machine, RunConfig(servo_period_s=0.003))
    with pytest.raises(MicrolatheError, match="unknown axis 'y'"):
        ServoLoop(machine, RunConfig(duration_s=0.01)).run({"y": OpenLoop(command=1.0)})


def test_result_arrays_have_servo_rate_shapes(machine):
    cfg = RunConfig(duration_s=0.05, trace_window_s=(0.01, 0.02))
    r = ServoLoop(machine, cfg).run({"x": OpenLoop(command=5.0)},
                                    references={"x": lambda t: 100.0 * t})
    n = 11
    assert r.time_s.shape == (n,) and r.qpos.shape == (n, machine.model.nq)
    ax = r.axes["x"]
    for arr in (ax.reference_um, ax.measured_um, ax.true_um, ax.command, ax.error_um):
        assert arr.shape == (n,)
    # the reference is sampled at the servo instants 0, 5, 10 ... ms (not one period late)
    np.testing.assert_allclose(ax.reference_um, 100.0 * 0.005 * np.arange(n), rtol=1e-12)
    assert np.all(np.abs(ax.measured_um - ax.true_um) <= 0.0625 / 2 + 1e-9)
    tr = r.trace
    # one row per physics step: each step as long as its phase's stride makes it (the shipped
    # 1,2,2,2: 2.5 us in the release, 5 us elsewhere), the rows spanning the 10 ms window
    strides = np.array(machine.phase_strides)
    assert tuple(strides) == (1, 2, 2, 2)
    np.testing.assert_allclose(np.diff(tr.time_s), machine.timestep_s * strides[tr.phase[1:]],
                               rtol=1e-6)
    assert tr.time_s[0] - 0.01 <= 2 * machine.timestep_s
    assert 0.02 - tr.time_s[-1] < 2 * machine.timestep_s
    # the clamp is released in phase 0 of a step cycle and engaged otherwise (a fine cycle,
    # every other one at full stroke): the flags are the clamping stage's friction MuJoCo
    # integrated with, not the plan's intention
    cycle = np.floor((tr.time_s - 1e-9) / 0.005).astype(int)  # cycle k plans at sample k
    stepping = ax.mode[cycle] == STEP
    released = ~tr.clamp_engaged["x"]
    assert np.any(stepping) and np.any(~stepping)
    np.testing.assert_array_equal(released, stepping & (tr.phase == 0))
    assert np.all(tr.clamp_engaged["z"])  # the idle axis never releases


def test_the_traced_feed_force_belongs_to_the_same_instant_as_the_positions(machine):
    """The physics-rate trace's force is the actuator force at the state after each step,
    as MuJoCo's own mj_forward computes it for that state (not the stale actuator_force
    that mj_step leaves, which belongs to the state before the step)."""
    import mujoco

    from microlathe_sim.servo.loop import _ActuatorForce

    cfg = RunConfig(duration_s=0.03, trace_window_s=(0.01, 0.02))
    u = 5.0
    r = ServoLoop(machine, cfg).run({"x": OpenLoop(command=u)})
    tr = r.trace
    m = machine.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    for _ in range(5):  # arbitrary states: positions, velocities, PZT extension
        d.qpos[:] = rng.normal(0, 1e-6, m.nq)
        d.qvel[:] = rng.normal(0, 1e-3, m.nv)
        d.act[:] = rng.normal(0, 1e-6, m.na)
        mujoco.mj_forward(m, d)
        for a in ("x", "z"):
            f = _ActuatorForce(m, machine.axis[a].feed_actuator)(d)
            # 1e-9 relative: the same affine law evaluated twice in float64
            assert f == pytest.approx(d.actuator_force[machine.axis[a].feed_actuator],
                                      rel=1e-9, abs=1e-12)
    # the traced force, recomputed from the trace's own rows: MuJoCo updates positions with
    # the new velocity, so v_k = (q_k - q_k-1) / h (h the step's length), and
    # F = k (ext - (main - stage)) - c v
    act = machine.axis["x"].feed_actuator
    k_n, c = float(m.actuator_gainprm[act, 0]), -float(m.actuator_biasprm[act, 2])
    elong = (tr.main_um["x"] - tr.clamp_stage_um["x"]) * 1e-6
    force = k_n * (tr.extension_um["x"][1:] * 1e-6 - elong[1:]) \
        - c * np.diff(elong) / np.diff(tr.time_s)  # each step's own length (its stride)
    # 1e-6 N: float rounding of micrometre positions times 1e7 N/m; the force of the state
    # before the step (what mj_step leaves in actuator_force) is off by up to 0.3 N here
    np.testing.assert_allclose(tr.feed_force_n["x"][1:], force, rtol=0, atol=1e-6)


def test_drive_saturates_both_ways_and_keeps_fine_moves_inside_the_pzt_range(machine):
    """Surviving mutants of the mutation run: the negative saturation and the PZT's range in
    fine mode were never exercised."""
    drive = StepFeedDrive(machine.design, phase_s=1.25e-3, command_gain_um=1.0,
                          fine_threshold_um=0.4, hysteresis=False, sequence="threshold")
    stroke = machine.design.pzt_stroke_m
    assert drive.plan(-100.0).move_m == pytest.approx(-stroke)
    assert drive.move_for(-100.0) == pytest.approx(-stroke)
    drive.reset()
    half_range = machine.design.pzt_range_m / 2  # 3.25 um
    ext, modes = 0.0, []
    for _ in range(40):  # 0.3 um fine moves one way: 10 fit in the 3.25 um half range
        p = drive.plan(0.3)
        modes.append(p.mode)
        ext += sum(r * 1.25e-3 for r in p.rates_m_s)
        assert abs(ext) <= half_range + 1e-12
    first_step = modes.index(STEP)
    assert modes[:first_step] == [FINE] * first_step and first_step == 10


def test_drive_starts_demagnetised_and_idles_with_no_move(machine):
    """Mutation-run survivors: the drive's reset state with hysteresis on, and the idle plan."""
    drive = StepFeedDrive(machine.design, phase_s=1.25e-3, command_gain_um=1.0,
                          fine_threshold_um=0.4, hysteresis=True)
    ref = PrandtlIshlinskii.for_loop(machine.design.pzt_stroke_m / 2,
                                     machine.design.pzt_hysteresis_ratio)
    ref.reset(0.0)
    p = drive.plan(0.3)  # a 0.3 um fine move from the demagnetised state
    assert p.mode == FINE
    assert p.rates_m_s[2] * 1.25e-3 == pytest.approx(ref.update(0.3e-6), rel=1e-12)
    idle = drive.plan(0.0)
    assert idle.mode == IDLE and idle.move_m == 0.0 and idle.clamp == (True,) * 4
    assert len(p.clamp) == 4 and len(p.rates_m_s) == 4


def _spring_back_m(design) -> float:
    """The smooth steps' added swing for the shipped two-element contacts, by hand: the PZT
    force swings by F + F_r; the main contact unloads on Masing's rule, twice its virgin
    displacement at (F + F_r)/2, on the first piece of the curve (stiffness 1.5 F / delta,
    valid below 0.75 F); the engaged clamp's contact takes F + F_r on its first piece too."""
    f, fr, fc = (design.main_friction_n, design.clamp_released_friction_n,
                 design.clamp_engaged_friction_n)
    delta = design.guide_presliding_m
    swing = f + fr
    assert swing / 2 <= 0.75 * f and swing <= 0.75 * fc  # the first pieces
    return (swing / design.pzt_stiffness_n_per_m + 2 * (swing / 2) / (1.5 * f / delta)
            + swing / (1.5 * fc / delta))


def test_smooth_drive_moves_with_the_pzt_first_and_sizes_its_steps_for_the_spring_back(machine):
    """The smooth sequence: a move the PZT has the range for is a fine move of any size; the
    step that re-centres the PZT swings by the move plus the spring-back (computed here by
    hand from the design) and starts at 80 % of the range on the far side."""
    design = machine.design
    drive = StepFeedDrive(design, phase_s=1.25e-3, command_gain_um=1.0,
                          fine_threshold_um=0.4, hysteresis=False, sequence="smooth")
    loss = _spring_back_m(design)
    assert drive.loss_m == pytest.approx(loss, rel=1e-9)
    full = design.pzt_stroke_m - loss  # the full move: its step swings by the stroke
    p = drive.plan(100.0)
    assert p.mode == FINE and p.move_m == pytest.approx(full) and all(p.clamp)
    assert p.rates_m_s[2] * 1.25e-3 == pytest.approx(full)
    p = drive.plan(100.0)  # 2 full moves do not fit in the 3.25 um half range: a step
    assert p.mode == STEP and p.clamp == (False, True, True, True)
    start = full + p.rates_m_s[0] * 1.25e-3
    assert start == pytest.approx(-0.8 * design.pzt_range_m / 2)
    assert p.rates_m_s[2] * 1.25e-3 == pytest.approx(design.pzt_stroke_m)
    # 40 small moves one way: fine until the range is used, the extension always inside it
    drive.reset()
    ext = 0.0
    modes = []
    for _ in range(40):
        q = drive.plan(0.45)
        modes.append(q.mode)
        ext += sum(r * 1.25e-3 for r in q.rates_m_s)
        assert abs(ext) <= design.pzt_range_m / 2 + 1e-12
    assert modes[:7] == [FINE] * 7 and modes[7] == STEP  # 7 x 0.45 = 3.15 um of 3.25


def test_smooth_steps_extend_the_pzt_by_its_rise_gain_times_the_move(machine):
    """With hysteresis, the step's push must extend the PZT by what a fine move of the same
    d would (its gain on a long rise, the PI model's weights summed) plus the spring-back: the
    drive inverts the PI model for the input swing; the forward model, evaluated here on the
    push's input, must give that extension."""
    design = machine.design
    drive = StepFeedDrive(design, phase_s=1.25e-3, command_gain_um=1.0,
                          fine_threshold_um=0.4, hysteresis=True, sequence="smooth")
    pi = PrandtlIshlinskii.for_loop(design.pzt_stroke_m / 2, design.pzt_hysteresis_ratio)
    gain = float(pi.w.sum())
    assert gain > 1.05  # the hysteresis really changes the swing
    d = 1.2e-6
    while (p := drive.plan(d / 1e-6)).mode != STEP:
        pass
    push = p.rates_m_s[2] * 1.25e-3
    assert push == pytest.approx(gain * d + _spring_back_m(design), rel=1e-6)


def test_the_drive_finds_the_input_that_reaches_an_extension_from_any_state(machine):
    """A smooth step starts by moving the PZT's input to where the extension is the range's
    margin (``StepFeedDrive._input_for``, an exact inversion of the play operators from their
    present state). The oracle is the forward model: the PI model evaluated at the input found
    (``peek``, the state unchanged) must give the wanted extension, from states left by random
    histories, for targets inside and beyond the operators' corners (both directions). The
    tolerance is rounding: 1e-12 of the 2.6 um stroke."""
    design = machine.design
    drive = StepFeedDrive(design, phase_s=1.25e-3, command_gain_um=1.0,
                          fine_threshold_um=0.4, hysteresis=True, sequence="smooth")
    h = drive.hysteresis
    half = design.pzt_stroke_m / 2
    rng = np.random.default_rng(5)
    for _ in range(40):
        h.reset(0.0)
        for v in rng.uniform(-half, half, rng.integers(1, 6)):  # a random history
            h.update(v)
        for target in (*rng.uniform(-1.5 * half, 1.5 * half, 5), h.peek(h.v)):
            v = drive._input_for(target)
            assert h.peek(v) == pytest.approx(target, abs=1e-12 * 2 * half)


def test_the_drive_finds_the_input_swing_of_any_rise(machine):
    """A smooth step's push is the input swing w whose rise, after a fall of at least twice the
    largest play, extends the PZT by the wanted amount (``StepFeedDrive._voltage_swing``: the
    rise is piecewise linear in w, corners where each play operator starts to move). The
    oracle is the forward model itself: fall far, rise by the w found, and read the extension
    gained, for rises on every piece (the first ones move only the low-radius operators) up to
    the full step. Rounding tolerance: 1e-12 of the stroke."""
    design = machine.design
    drive = StepFeedDrive(design, phase_s=1.25e-3, command_gain_um=1.0,
                          fine_threshold_um=0.4, hysteresis=True, sequence="smooth")
    pzt = PrandtlIshlinskii.for_loop(design.pzt_stroke_m / 2, design.pzt_hysteresis_ratio)
    stroke = design.pzt_stroke_m
    corners = np.sort(2 * pzt.r)
    # the rise at each corner and half way between them, then beyond the last one
    rises = []
    for w in (*corners[1:], *(0.5 * (corners[1:] + corners[:-1])), 1.2 * corners[-1]):
        pzt.reset(0.0)
        pzt.update(-stroke)  # the fall: more than twice the largest play
        low = pzt.update(-stroke)
        rises.append(pzt.update(-stroke + w) - low)
    # the pieces really differ in slope (the first moves the linear operator alone): a
    # curve that a single straight line would miss
    assert rises[0] / corners[1] < 0.8 * pzt.w.sum()
    for rise in rises:
        w = drive._voltage_swing(rise)
        pzt.reset(0.0)
        pzt.update(-stroke)
        low = pzt.update(-stroke)
        assert pzt.update(-stroke + w) - low == pytest.approx(rise, abs=1e-12 * stroke)
