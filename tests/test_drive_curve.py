"""Hysteresis compensation on the machine: the drive's per-cycle curve identified by a ladder
of steady commands (microlathe_sim/experiments/drive_curve.py), then checked at commands the
ladder never ran. On the threshold sequence, whose curve has the dead zone the compensation
was built for (the smooth sequence's curve is nearly linear: tests/test_drive_sequence.py)."""

import numpy as np
import pytest

from controllers import OpenLoop
from controllers.hysteresis import HysteresisCompensation
from microlathe_sim.experiments.drive_curve import identify_drive, measure_moves
from microlathe_sim.servo import RunConfig, ServoLoop

OLD = "threshold"


@pytest.fixture(scope="module")
def drive(machine):
    return identify_drive(machine, "x", RunConfig(drive_sequence=OLD))


def _move_per_cycle(machine, controller, run_s=0.25, settle_s=0.05):
    r = ServoLoop(machine, RunConfig(duration_s=run_s, drive_sequence=OLD)).run(
        {"x": controller}, references={"x": lambda t: 0.0 * t})
    late = r.time_s >= settle_s
    return np.polyfit(r.time_s[late], r.axes["x"].measured_um[late], 1)[0] * 0.005


@pytest.mark.slow
def test_the_ladder_shows_the_drives_dead_zone_and_the_fit_follows_it(drive):
    """Steps just above the fine limit make no move (the spring-back and the PZT's small-loop
    gain eat them), the full step most of its swing; the fitted curve follows every point
    within 0.03 um (a few percent of the full step, the fit's 12-operator resolution)."""
    d, moves = np.array(drive.ladder["d_um"]), np.array(drive.ladder["move_um"])
    assert np.all(np.abs(moves[(d > 0.4) & (d < 0.65)]) < 0.01)
    assert 0.7 < moves[-1] / d[-1] < 0.95
    fitted = np.array([drive.move_um(v) for v in d])
    np.testing.assert_allclose(fitted, moves, rtol=0, atol=0.03)


@pytest.mark.parametrize("d_um", [0.25, 0.55, 1.1, 1.65])
@pytest.mark.slow
def test_the_compensated_drive_is_linear(machine, drive, d_um):
    """At commands between the ladder's, through the per-cycle inverse, the slide moves the
    full step's secant times the nominal move. Tolerance 0.04 um: the fit's 0.03 um and the
    encoder slope's count over 40 cycles (62.5 nm / 40). Uncompensated, 0.55 um makes nothing
    and 1.1 um a third of the line (so the check can fail)."""
    u = d_um / drive.command_gain_um
    made = _move_per_cycle(machine, HysteresisCompensation(OpenLoop(command=u), drive))
    assert made == pytest.approx(drive.target_gain * d_um, abs=0.04)
    raw = _move_per_cycle(machine, OpenLoop(command=u))
    if d_um in (0.55, 1.1):
        assert abs(raw - drive.target_gain * d_um) > 0.3


@pytest.mark.slow
def test_hysteresis_off_lengthens_the_mid_steps_by_the_pzt_models_deficit(machine):
    """The ladder is a hysteresis measurement: switched off, a 1 um step gains what the drive's
    PI model loses on a symmetric loop of +-0.5 um, d - 2 loading(d/2) = 0.143 um (computed here
    from the machine's own PZT model). Tolerance 0.03 um (the encoder slope, the contacts'
    compliance that shares the extension)."""
    from controllers.hysteresis import PlayModel
    from microlathe_sim.machine import Machine, MachineParams
    from microlathe_sim.machine.hysteresis import PrandtlIshlinskii

    off = Machine.load(params=MachineParams(pzt_hysteresis=False))
    d = 1.0
    _, on_moves = measure_moves(machine, "x", RunConfig(drive_sequence=OLD), ladder_um=(d,))
    _, off_moves = measure_moves(off, "x", RunConfig(drive_sequence=OLD), ladder_um=(d,))
    pzt = PrandtlIshlinskii.for_loop(machine.design.pzt_stroke_m * 1e6 / 2,
                                     machine.design.pzt_hysteresis_ratio)
    deficit = d - 2 * PlayModel(pzt.r, pzt.w).loading(d / 2)
    assert deficit > 0.1
    assert off_moves[0] - on_moves[0] == pytest.approx(deficit, abs=0.03)


@pytest.mark.slow
def test_the_drive_curve_command_writes_its_figures(tmp_path):
    from helpers import microlathe, strict_loads

    out = strict_loads(microlathe("drive-curve", "--axis", "z", "--out", tmp_path / "dc",
                                  "--json").stdout)
    assert out["axis"] == "z" and len(out["move_um"]) == len(out["commanded_move_um"])
    # the full step is the ladder's last rung and the compensated gain its secant
    assert out["compensated_gain"] == pytest.approx(
        out["model_move_um"][-1] / out["commanded_move_um"][-1])
    saved = strict_loads((tmp_path / "dc" / "drive_curve.json").read_text())
    assert saved["move_um"] == out["move_um"]
    assert (tmp_path / "dc" / "drive_curve.png").stat().st_size > 10_000
