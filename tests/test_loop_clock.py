"""The servo loop's clock and records: every servo period runs its whole span of physics however
it is cut (a process's chunks, a long period's several drive cycles, the command latency), a
process is called around the chunks it asks for, the recorded move and true position are the
commanded move and MuJoCo's, a run that blows up says when in MuJoCo's own words, a controller
is handed its reference ahead (sampled or a function) and a reference warp's values, and a run
gives back MuJoCo's warning handler and leaves the PZTs idle.

Oracles that share nothing with the loop's bookkeeping: the physics time MuJoCo itself keeps
(``MjData.time``) against the periods' count times their length; the drive gains read from the
MJCF's own text; MuJoCo's joint positions and its own warnings; the values the test's warp and
references give. (Mutation testing of ``servo/loop.py`` found each of these unguarded.)
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from controllers import OpenLoop
from microlathe_sim import RunConfig, ServoLoop
from tests.helpers import make_mujoco_warn, microlathe

MODEL_XML = Path(__file__).resolve().parents[1] / "model" / "microlathe.xml"
PHASES = 4


class _Counting:
    """A process that only notes the physics time at each chunk's start and end."""

    def __init__(self, chunks: int) -> None:
        self.chunks_per_phase = chunks
        self.starts: list[float] = []
        self.ends: list[float] = []

    def before(self, m, d):
        self.starts.append(d.time)

    def after(self, m, d):
        self.ends.append(d.time)

    def end(self, m, d):
        pass


def _run(machine, cfg, process=None):
    loop = ServoLoop(machine, cfg)
    loop.run({"x": OpenLoop(command=0.5), "z": OpenLoop(command=-0.5)}, process=process)
    return loop


@pytest.mark.parametrize("chunks", [1, 3])
def test_a_process_is_called_around_each_chunk_it_asks_for(machine, chunks):
    """No latency: the drive cycles start on the servo ticks, so the chunks start at
    i x phase / chunks on the timestep grid (the loop rounds to whole timesteps: half a
    timestep is the tolerance), and each chunk ends where the next starts."""
    cfg = RunConfig(duration_s=0.02, command_latency_s=0.0)
    proc = _Counting(chunks)
    loop = _run(machine, cfg, proc)
    dt = machine.timestep_s
    phase_s = machine.cycle_period_s / PHASES
    n = loop.n_ticks * PHASES * chunks
    assert len(proc.starts) == len(proc.ends) == n
    ideal = np.arange(n) * phase_s / chunks
    np.testing.assert_allclose(proc.starts, ideal, rtol=0, atol=0.5 * dt + 1e-12)
    np.testing.assert_allclose(proc.ends[:-1], proc.starts[1:], rtol=0, atol=1e-12)
    # the clock: 4 periods of 5 ms, to rounding (1e-12 s: a few thousand float additions)
    assert loop.data.time == pytest.approx(cfg.duration_s, abs=1e-12)


def test_more_chunks_than_timesteps_still_run_every_timestep(machine):
    """A process asking for more chunks than a phase has timesteps gets one chunk a timestep
    (empty chunks are skipped, not the rest of the phase), in the long-stride phases too,
    where a one-timestep chunk is shorter than the stride."""
    cfg = RunConfig(duration_s=0.01)  # the shipped latency: the periods cut mid-cycle
    proc = _Counting(10**6)
    loop = _run(machine, cfg, proc)
    dt = machine.timestep_s
    assert loop.data.time == pytest.approx(cfg.duration_s, abs=1e-12)
    steps = np.diff(np.r_[proc.starts, loop.data.time])
    np.testing.assert_allclose(steps, dt, rtol=1e-6)  # every chunk exactly one timestep
    assert len(proc.starts) == round(cfg.duration_s / dt)


@pytest.mark.parametrize("latency_s", [0.0, None])  # None: the model's calibrated 1.35 ms
def test_every_cycle_of_a_long_servo_period_runs_whole(machine, latency_s):
    """A 10 ms servo period is two drive cycles; the latency splits the first of them across
    periods, never shortens the others: MuJoCo's clock ends on the duration."""
    cfg = RunConfig(duration_s=0.05, servo_period_s=0.01, command_latency_s=latency_s)
    loop = _run(machine, cfg)
    assert loop.cycles_per_tick == 2
    assert loop.data.time == pytest.approx(cfg.duration_s, abs=1e-12)


def _design_numeric(name: str) -> float:
    """A design value as the MJCF's text states it (a regular expression: the file's comments
    hold "--", which strict XML parsers refuse and MuJoCo's accepts)."""
    text = MODEL_XML.read_text()
    return float(re.search(rf'<numeric name="{name}" data="([^"]+)"', text).group(1))


def test_the_recorded_move_is_the_command_times_the_models_gain(machine):
    """Eq. 10's move d = gain x u, per axis, with the gains as the MJCF states them (um per
    unit command); 0.5 and -0.25 are inside the drive's range, so nothing clips them."""
    cfg = RunConfig(duration_s=0.02)
    loop = ServoLoop(machine, cfg)
    res = loop.run({"x": OpenLoop(command=0.5), "z": OpenLoop(command=-0.25)})
    gx, gz = _design_numeric("drive_command_gain_um"), _design_numeric("drive_command_gain_z_um")
    # the last sample closes the run and drives nothing; the others carry the move
    np.testing.assert_allclose(res.axes["x"].move_um[:-1], 0.5 * gx, rtol=1e-12)
    np.testing.assert_allclose(res.axes["z"].move_um[:-1], -0.25 * gz, rtol=1e-12)


def test_a_diverging_run_gives_the_blow_ups_time_in_mujocos_words():
    """A PZT ten times stiffer stepped at 25 us diverges within a period or two. The one-line
    error folds in MuJoCo's own warning; the time it names is MuJoCo's (its ``Time =``), and
    lies inside the servo period the error names."""
    out = microlathe("run", "--trajectory", "step", "--controller", "pi", "--duration", "0.05",
                     "--set", "pzt.stiffness_n_per_m=1e8", "--set", "sim.timestep_s=2.5e-5",
                     "--set", "guide.presliding_um=0", check=False)
    assert out.returncode == 2
    msg = out.stderr.strip()
    assert len(msg.splitlines()) == 1 and "Traceback" not in msg
    assert "Nan, Inf or huge value in QACC" in msg  # MuJoCo's words, not ours
    hit = re.search(r"diverged at t=(\S+) s of physics time, in the servo period from t=(\S+) s",
                    msg)
    assert hit, msg
    blew, period = float(hit.group(1)), float(hit.group(2))
    said = float(re.search(r"Time = ([0-9.]+)\)", msg).group(1))  # ends ")": no stray "."
    assert blew == pytest.approx(said, abs=1e-4)  # MuJoCo prints 4 decimals
    assert period <= blew <= period + 0.005 + 1e-9


def test_a_process_leaves_the_physics_rate_trace_as_it_is_without_one(machine):
    """The trace records each step in its window whether or not a process chunks the phases:
    a process that changes nothing (it only reads the clock) leaves the traced arrays equal,
    value for value, to a run without it, and the trace spans its window."""
    cfg = RunConfig(duration_s=0.015, command_latency_s=0.0, trace_window_s=(0.005, 0.01))
    plain = ServoLoop(machine, cfg)
    a = plain.run({"x": OpenLoop(command=0.5), "z": OpenLoop(command=-0.5)}).trace
    chunked = ServoLoop(machine, cfg)
    b = chunked.run({"x": OpenLoop(command=0.5), "z": OpenLoop(command=-0.5)},
                    process=_Counting(1)).trace
    assert a.time_s.size > 0 and a.time_s.size == b.time_s.size
    np.testing.assert_array_equal(a.time_s, b.time_s)
    np.testing.assert_array_equal(a.main_um["x"], b.main_um["x"])
    dt = machine.timestep_s
    assert a.time_s[0] == pytest.approx(0.005 + dt, abs=1e-12)  # the state after the first step
    assert a.time_s[-1] == pytest.approx(0.01, abs=1e-12)


class _Ahead:
    """A controller that keeps the reference-ahead function the loop hands it, commanding 0."""

    def __init__(self):
        self.ahead = None

    def reset(self):
        pass

    def set_reference_ahead(self, f):
        self.ahead = f

    def update(self, r, y):
        return 0.0


def test_a_sampled_reference_is_handed_over_interpolated_and_held_at_its_ends(machine):
    """An NC plan's reference is an array of samples, one a servo tick: the controller's
    reference ahead is that ramp between samples (a straight line: interpolation is exact)
    and holds the end values outside; a reference function given as a constant integer comes
    back as floats of the asked shape; an axis with no reference is handed zero."""
    cfg = RunConfig(duration_s=0.02)  # 4 ticks, 5 samples (0 to 20 ms)
    ramp = 2.0 * np.arange(5)  # um: 2 um a tick, 400 um/s
    x, z = _Ahead(), _Ahead()
    ServoLoop(machine, cfg).run({"x": x, "z": z}, references={"x": ramp})
    t = np.array([-1.0, 0.0, 0.0025, 0.0121, 0.02, 3.0])
    np.testing.assert_allclose(x.ahead(t), [0.0, 0.0, 1.0, 4.84, 8.0, 8.0], rtol=1e-12)
    np.testing.assert_array_equal(z.ahead(t), np.zeros_like(t))
    c = _Ahead()
    ServoLoop(machine, cfg).run({"x": c}, references={"x": lambda t: 3})
    got = c.ahead(np.zeros((2, 3)))
    assert got.shape == (2, 3) and got.dtype == np.float64 and np.all(got == 3.0)


def test_a_run_gives_mujocos_warning_handler_back_and_times_its_periods(machine):
    """While it steps, the loop takes MuJoCo's warnings (to fold them into its messages);
    after the run the caller's handler is back and hears MuJoCo's next warning. The run's
    wall time is the sum of its periods': at most the time the whole call took, and most of
    it (what lies outside the periods, MjData's creation and the result, is small)."""
    import time

    import mujoco

    said = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(said.append)
    try:
        loop = ServoLoop(machine, RunConfig(duration_s=0.05))
        w0 = time.perf_counter()
        res = loop.run({"x": OpenLoop(command=0.5)})
        whole = time.perf_counter() - w0
        assert mujoco.get_mju_user_warning() == said.append
        make_mujoco_warn()
    finally:
        mujoco.set_mju_user_warning(previous)
    assert len(said) == 1 and "unstable" in said[0]
    # ten periods: a wall time of the last period alone would be about a tenth of the call's
    assert 0.5 * whole < res.wall_s <= whole


class _Recorder:
    """A controller that notes each reference it is given, commanding 0."""

    def __init__(self):
        self.refs = []

    def reset(self):
        self.refs.clear()

    def update(self, r, y):
        self.refs.append(r)
        return 0.0


def test_a_reference_warp_is_asked_at_each_sample_with_the_spindles_state(machine):
    """``reference_warp(k, spindle_rad_s, spindle_angle_rad)`` (an NC program's spindle-
    synchronised feed) is called once a sample, in order, with what MuJoCo's spindle sensor
    and joint read at that sample (the run's own records), before the controllers: the
    reference it returns is the one the controller is given, and the one recorded."""
    calls = []

    def warp(k, speed, angle):
        calls.append((k, speed, angle))
        return {"x": 0.5 * k}

    ctl = _Recorder()
    loop = ServoLoop(machine, RunConfig(duration_s=0.03))
    res = loop.run({"x": ctl}, reference_warp=warp)
    ks = [c[0] for c in calls]
    assert ks == list(range(loop.n_ticks + 1))
    np.testing.assert_array_equal([c[1] for c in calls], res.spindle_speed_rad_s)
    assert calls[-1][2] == loop.data.qpos[machine.spindle_qpos]  # the last sample: the end state
    assert len({c[2] for c in calls}) > 1  # the spindle turns (6 V): the angle moves on
    np.testing.assert_array_equal(ctl.refs, 0.5 * np.arange(len(ctl.refs)))
    np.testing.assert_array_equal(res.axes["x"].reference_um, 0.5 * np.arange(len(ks)))


def test_the_recorded_true_position_is_mujocos(machine):
    """The run's ``true_um`` is MuJoCo's main-slide joint position in micrometres: at the end
    of a run, the last sample against the simulation's final state."""
    loop = ServoLoop(machine, RunConfig(duration_s=0.02))
    res = loop.run({"x": OpenLoop(command=0.5), "z": OpenLoop(command=-0.5)})
    for a in ("x", "z"):
        qpos = loop.data.qpos[machine.axis[a].main_qpos]
        assert res.axes[a].true_um[-1] == qpos * 1e6 and abs(qpos) > 1e-7  # it moved


def test_a_reference_warp_sets_the_spindle_voltage_of_its_sample(machine):
    """A warp's ``spindle_v`` replaces that sample's voltage of the program (the speed loop off:
    the voltage applied is then the program's), on a copy: the caller's array is unchanged."""
    cfg = RunConfig(duration_s=0.02, spindle_speed_loop=False)
    volts = np.full(5, 6.0)
    loop = ServoLoop(machine, cfg)
    res = loop.run({"x": _Recorder()}, spindle_voltage_v=volts,
                   reference_warp=lambda k, speed, angle: {"spindle_v": 3.0 + 0.5 * k})
    np.testing.assert_array_equal(res.meta["spindle_voltage_v"], 3.0 + 0.5 * np.arange(5))
    np.testing.assert_array_equal(volts, 6.0)
    # a warp that gives references only leaves the program's voltages as they are
    res = ServoLoop(machine, cfg).run({"x": _Recorder()}, spindle_voltage_v=volts,
                                      reference_warp=lambda k, speed, angle: {"x": 1.0})
    np.testing.assert_array_equal(res.meta["spindle_voltage_v"], 6.0)


def test_a_finished_run_leaves_the_pzts_idle(machine):
    """After the run the feed PZTs' amplifiers are idle: MuJoCo stepped on from the final
    state (a caller's own physics after the run) leaves each PZT's extension where it is."""
    import mujoco

    loop = ServoLoop(machine, RunConfig(duration_s=0.02))
    loop.run({"x": OpenLoop(command=0.5), "z": OpenLoop(command=-0.5)})
    m, d = machine.model, loop.data
    acts = [machine.axis[a].feed_act for a in ("x", "z")]
    before = d.act[acts].copy()
    mujoco.mj_step(m, d, nstep=400)  # 1 ms
    np.testing.assert_array_equal(d.act[acts], before)
