"""Identify the drive's per-cycle move curve on the machine, for hysteresis compensation.

The experiment (what an engineer would do on the real machine at commissioning): hold a steady
command ``u`` on one axis, open loop, and read the mean move per cycle off the encoder (a
straight-line fit of the encoder reading over the run after a settling time); repeat for a
ladder of commands from fine moves to the full step. The feed PZT's hysteresis shows in the
step cycles as a loading curve (each step sweeps the PZT from -d/2 to +d/2, a symmetric loop
whose excursion is twice the PI model's loading curve at d/2), together with the spring-back
the slide loses when the clamp lets go (a dead zone). The fine moves' mean gain includes the
contacts' compliance and the PZT's re-centring steps.

:func:`identify_drive` fits a :class:`controllers.hysteresis.StepFeedModel` to the points: the
fine moves' gain by least squares through the origin, the steps' curve as a PI loading curve
(NNLS weights over evenly spaced thresholds). ``pi_hc`` and ``rm_hc`` wrap PI and RM in its
per-cycle inverse.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers import OpenLoop
from controllers.hysteresis import StepFeedModel, fit_play_model
from microlathe_sim.machine.drive import full_move_m
from microlathe_sim.servo import RunConfig, ServoLoop

LADDER_UM = (0.1, 0.2, 0.3, 0.38, 0.45, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2, 1.5, 1.8, 2.1)
"""Commanded moves d [um] of the ladder; the full step is added from the machine."""
RUN_S = 0.25
SETTLE_S = 0.05
STEP_THRESHOLDS = 12

def measure_moves(machine, axis: str, config: RunConfig, ladder_um=LADDER_UM,
                  run_s: float = RUN_S, settle_s: float = SETTLE_S,
                  add_full: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The ladder's commanded moves d and the mean move per cycle each made [um], read off the
    encoder. ``config`` is the run's (servo period, latency, encoder noise); its duration is
    replaced by ``run_s``. ``add_full``: the full move is added and rungs above it dropped;
    else the ladder is run as given (to compare machines on one ladder)."""
    cfg = dataclasses.replace(config.resolve(machine), duration_s=run_s, trace_window_s=None)
    gain = cfg.gain_um(axis)
    full = full_move_m(machine.design, cfg.drive_sequence, cfg.hysteresis) * 1e6
    if add_full:
        d = np.array(sorted({*ladder_um, full}))
        d = d[d <= full]
    else:
        d = np.asarray(ladder_um, dtype=float)
    moves = []
    for di in d:
        r = ServoLoop(machine, cfg).run({axis: OpenLoop(command=di / gain)},
                                        references={axis: lambda t: 0.0 * t})
        t = r.time_s
        late = t >= settle_s
        slope = np.polyfit(t[late], r.axes[axis].measured_um[late], 1)[0]
        moves.append(slope * config.servo_period_s)
    return d, np.array(moves)


def fit_drive(d_um, moves_um, *, command_gain_um: float, fine_threshold_um: float,
              full_step_um: float) -> StepFeedModel:
    """A :class:`StepFeedModel` from the ladder's points."""
    d = np.asarray(d_um, dtype=float)
    m = np.maximum(np.asarray(moves_um, dtype=float), 0.0)  # a move backwards is noise
    fine = d < fine_threshold_um
    if (fine.sum() < 1 and fine_threshold_um > 0) or (~fine).sum() < 2:
        raise ValueError("the ladder needs fine moves and at least two steps")
    # no fine mode (a threshold of 0): every move is a step, the fine gain is never used
    fine_gain = float(d[fine] @ m[fine] / (d[fine] @ d[fine])) if fine.any() else 1.0
    thresholds = np.linspace(0.0, full_step_um, STEP_THRESHOLDS, endpoint=False)
    step = fit_play_model(d[~fine], m[~fine], thresholds)
    return StepFeedModel(command_gain_um=command_gain_um, fine_threshold_um=fine_threshold_um,
                         fine_gain=fine_gain,
                         fine_max_move_um=float(m[fine].max()) if fine.any() else 0.0,
                         step=step, full_step_um=full_step_um)


def identify_drive(machine, axis: str, config: RunConfig) -> StepFeedModel:
    """Run the ladder on ``axis`` and fit its model. It costs a ladder of open-loop runs:
    identify once per machine and settings (``experiments.closed_loop.identify_drives``) and
    hand the model to every run that needs it."""
    cfg = config.resolve(machine)
    d, moves = measure_moves(machine, axis, cfg)
    model = fit_drive(d, moves, command_gain_um=cfg.gain_um(axis),
                      fine_threshold_um=cfg.fine_threshold_um,
                      full_step_um=full_move_m(machine.design, cfg.drive_sequence,
                                               cfg.hysteresis) * 1e6)
    model.ladder = {"d_um": d.tolist(), "move_um": moves.tolist()}
    return model


TEST_NAMES = ("linear", "sine", "step", "circle")


def drive_design(machine, config: RunConfig) -> dict:
    """The smooth sequence's design values for ``machine`` (machine/drive.py): the
    spring-back a step adds to its swing, the PZT's rise gain, the full move [um]."""
    from microlathe_sim.machine.drive import rise_gain, step_loss_m

    cfg = config.resolve(machine)
    return {"spring_back_um": step_loss_m(machine.design) * 1e6,
            "rise_gain": rise_gain(machine.design, cfg.hysteresis),
            "full_move_um": full_move_m(machine.design, cfg.drive_sequence,
                                        cfg.hysteresis) * 1e6,
            "pzt_stroke_um": machine.design.pzt_stroke_m * 1e6}


def test_moves_um(axis: str, period_s: float = 0.005) -> dict[str, dict[str, float]]:
    """The moves per servo period that the paper's four tests ask of ``axis`` [um]: the
    reference's increments over each period, their median (of the moving periods) and
    largest. The step's 100 um asks for the full move until it is made; its increment here is
    the reference's own (one jump), so its row gives the jump."""
    from microlathe_sim.experiments.trajectories import TRAJECTORIES

    out = {}
    for name in TEST_NAMES:
        traj = TRAJECTORIES[name]
        refs = traj.references(axis)
        if axis not in refs:
            continue
        t = np.arange(0.0, traj.default_duration_s + period_s / 2, period_s)
        inc = np.abs(np.diff(refs[axis](t)))
        if name == "step":  # asks for the full move until it is nearly there
            inc = np.r_[float(refs[axis](np.array([0.0]))[0]), inc]
        moving = inc[inc > 1e-9]
        out[name] = {"median_um": float(np.median(moving)), "max_um": float(moving.max())}
    return out


def curve_band(settings, axis: str, ladder_um=None, laws=None, model_path=None) -> dict:
    """The drive's curve under each pre-sliding law (``guide.presliding_law``), the run's
    sequence and settings otherwise: ``{law: {"d_um": [...], "move_um": [...]}}``, and the
    band's lower and upper edge (the smallest and largest move over the laws at each d)."""
    from microlathe_sim.machine.friction import PRESLIDING_LAWS

    laws = tuple(laws or PRESLIDING_LAWS)
    curves = {}
    for law in laws:
        machine = _machine_with_law(settings, law, model_path)
        cfg = settings.run_config(machine, RUN_S)
        d, moves = measure_moves(machine, axis, cfg, **(
            {"ladder_um": ladder_um, "add_full": False} if ladder_um is not None else {}))
        curves[law] = {"d_um": d.tolist(), "move_um": moves.tolist()}
    stack = np.array([c["move_um"] for c in curves.values()])
    return {"laws": curves, "lower_um": stack.min(axis=0).tolist(),
            "upper_um": stack.max(axis=0).tolist(),
            "d_um": next(iter(curves.values()))["d_um"]}


def _machine_with_law(settings, law: str, model_path=None):
    changed = dataclasses.replace(settings, machine=settings.machine.replace(
        guide_presliding_law=law))
    return changed.load_machine(model_path)
