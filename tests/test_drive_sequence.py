"""The drive's command-to-move curve (microlathe_sim/machine/drive.py): the smooth sequence
makes every move from 0 to the full one, monotone, within a stated band; the threshold sequence
(the earlier drive) keeps its hole; the curve under each pre-sliding law stays inside the band."""

import numpy as np
import pytest

from microlathe_sim.experiments.drive_curve import measure_moves
from microlathe_sim.machine import Machine, MachineParams
from microlathe_sim.machine.drive import full_move_m, rise_gain
from microlathe_sim.servo import RunConfig

RUNGS = 40
RUN_S = 0.25  # 40 cycles after the 50 ms settling: the encoder slope resolves 62.5 nm / 40


def _ladder(machine, sequence):
    full = full_move_m(machine.design, sequence) * 1e6
    return np.linspace(full / RUNGS, full, RUNGS)


@pytest.mark.slow
@pytest.mark.parametrize("axis", ["x", "z"])
def test_the_smooth_drive_makes_every_move_monotone_within_its_band(machine, axis):
    """40 steady commands from 0 to the full move: each makes more than the one before (rungs
    42-46 nm apart, moves ~1.1 times that: the encoder slope resolves 2 nm, so a strict
    increase can fail only by a real dip), and the moves follow the drive's design line, the
    PZT's rise gain times d (its fine moves' gain on a long rise, every play operator moving):
    within 15 % from 0.25 um (measured 0.89-1.03 of it on x, 0.87-0.94 on z: the steps'
    dynamic spring-back is not in the static design). Smaller moves spend their few
    micrometres of PZT input near the last turning point, where only the linear operator and
    the smallest plays move: there the floor is that slope, the PI model's w0 (0.79)."""
    cfg = RunConfig(drive_sequence="smooth")
    d, moves = measure_moves(machine, axis, cfg, ladder_um=_ladder(machine, "smooth"),
                             run_s=RUN_S, add_full=False)
    assert np.all(np.diff(moves) > 0), np.round(moves, 4)
    line = rise_gain(machine.design) * d
    big = d >= 0.25
    np.testing.assert_allclose(moves[big], line[big], rtol=0.15)
    w0 = _pzt(machine).w[0]
    assert np.all(moves[~big] >= 0.95 * w0 * d[~big]) and np.all(moves <= 1.15 * line)


def _pzt(machine):
    from microlathe_sim.machine.hysteresis import PrandtlIshlinskii

    return PrandtlIshlinskii.for_loop(machine.design.pzt_stroke_m / 2,
                                      machine.design.pzt_hysteresis_ratio)


@pytest.mark.slow
def test_the_threshold_drive_keeps_its_hole_and_fails_the_monotone_check(machine):
    """The earlier sequence on the same ladder: the commands of 0.45-0.7 um (steps that lose
    the spring-back) make no move at all while 0.38 um (fine) does: the check above fails."""
    cfg = RunConfig(drive_sequence="threshold")
    d, moves = measure_moves(machine, "x", cfg, ladder_um=(0.38, 0.45, 0.55, 0.65),
                             run_s=RUN_S, add_full=False)
    assert moves[0] > 0.2
    assert np.all(np.abs(moves[1:]) < 0.01), moves
    assert not np.all(np.diff(moves) > 0)


@pytest.mark.slow
def test_the_smooth_curve_under_the_smooth_contact_law_stays_in_the_band(machine):
    """guide.presliding_law=maxwell8 (eight elements on a smooth virgin curve): the same
    monotone curve within the same 15 % band on a coarser ladder; the laws' spring-backs
    differ (computed from each law's virgin curve), so their curves differ by a few per cent."""
    smooth_law = Machine.load(params=MachineParams(guide_presliding_law="maxwell8"))
    assert smooth_law.design.guide_presliding_law == "maxwell8"
    ladder = _ladder(smooth_law, "smooth")[::5]
    cfg = RunConfig(drive_sequence="smooth")
    d, moves = measure_moves(smooth_law, "x", cfg, ladder_um=ladder, run_s=RUN_S,
                             add_full=False)
    assert np.all(np.diff(moves) > 0)
    np.testing.assert_allclose(moves, rise_gain(smooth_law.design) * d, rtol=0.15)
    _, shipped = measure_moves(machine, "x", cfg, ladder_um=ladder, run_s=RUN_S,
                               add_full=False)
    assert 0.0 < np.max(np.abs(moves - shipped)) < 0.1 * np.max(shipped)
