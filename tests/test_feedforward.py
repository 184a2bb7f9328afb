"""Feedforward with preview and cross-coupled contour control (controllers/feedforward.py,
controllers/contouring.py), on linear plants with analytic answers and on the machine."""

import math

import numpy as np
import pytest

from controllers import PI, ReferenceModel
from controllers.contouring import CrossCoupled
from controllers.feedforward import Eq10, Feedforward
from microlathe_sim.experiments.trajectories import LINEAR_REVERSAL_S, LINEAR_SPEED_UM_S, linear

A1, A2, T = 6.67e-6, 0.0033, 0.005  # the paper's eq. 10 and servo period
TAU = 1.35e-3  # the command's delay (the machine's latency)
COUNT = 0.0625  # the 62.5 nm encoder [um]
DV = 2 * LINEAR_SPEED_UM_S  # the linear test's change of velocity at its reversal [um/s]


def run_eq10(ctl, reference, *, tau=TAU, alpha1=A1, alpha2=A2, count=COUNT, duration=2.5,
             hand_over=True):
    """``ctl`` on eq. 10, alpha1 y'' + alpha2 y' = u(t - tau), u held over each period
    (integrated exactly), the position read by an encoder rounding to ``count``. Returns the
    sample times and the true error r - y at them."""
    n = int(round(duration / T)) + 1
    t = np.arange(n) * T
    ctl.reset()
    if hand_over and hasattr(ctl, "set_reference_ahead"):
        ctl.set_reference_ahead(reference)
    r = reference(t)
    y = w = u_prev = 0.0
    err = np.zeros(n)
    lag = alpha1 / alpha2

    def hold(y, w, u, s):  # exact over s seconds at constant u
        v = u / alpha2
        if lag == 0:
            return y + v * s, v
        decay = math.exp(-s / lag)
        return y + v * s + (w - v) * lag * (1 - decay), v + (w - v) * decay

    for k in range(n):
        err[k] = r[k] - y
        meas = count * math.floor(y / count + 0.5) if count else y
        u = ctl.update(float(r[k]), meas)
        y, w = hold(y, w, u_prev, tau)
        y, w = hold(y, w, u, T - tau)
        u_prev = u
    return t, err


def windows(t):
    """The linear test's ramps (after 0.1 s, 0.1 s either side of the reversal left out) and
    its reversal (inside), as ``ramp_and_reversal_masks`` takes them."""
    near = np.abs(t - LINEAR_REVERSAL_S) <= 0.1
    return (t >= 0.1) & ~near, near


def interpolation_bound(tau=TAU):
    """The reversal's error of an exact feedforward on the pure integrator: the slide moves
    linearly between the instants t_k + tau, where it meets the reference, so at the sample
    the reversal falls on (tau after the last meeting, T - tau before the next) it is off the
    V-shaped reference by dv tau (T - tau) / T [um]."""
    return DV * tau * (T - tau) / T


@pytest.mark.parametrize("feedback", [PI, lambda: ReferenceModel(discretization="tustin",
                                                                  warn=False)],
                         ids=["pi", "rm"])
def test_exact_preview_makes_the_reversal_exactly_the_interpolation_bound(feedback):
    """Pure integrator (alpha1 = 0), no encoder quantisation: the error vanishes on the ramps
    and the reversal's peak is the analytic dv tau (T - tau) / T; with the preview's sign
    wrong the reversal swings by at least dv x T, the bound of feedback alone."""
    exact = Feedforward(feedback(), Eq10(0.0, A2), TAU + T / 2)
    t, e = run_eq10(exact, linear, alpha1=0.0, count=0.0)
    ramp, rev = windows(t)
    # the ramps: zero but for the start-up's and the reversal's decaying feedback
    # transients, whose tails are below a nanometre here (1e-3 um: well under a count)
    assert np.abs(e[ramp]).max() < 1e-3
    # exact in theory; 1e-6 um covers the floating point of 500 steps
    assert np.abs(e[rev]).max() == pytest.approx(interpolation_bound(), abs=1e-6)
    wrong = Feedforward(feedback(), Eq10(0.0, A2), -(TAU + T / 2))
    t, e = run_eq10(wrong, linear, alpha1=0.0, count=0.0)
    assert np.abs(e[rev]).max() >= DV * T - 1e-9


@pytest.mark.parametrize("feedback", [PI, lambda: ReferenceModel(discretization="tustin",
                                                                  warn=False)],
                         ids=["pi", "rm"])
def test_on_eq_10_with_a_delay_the_ramp_error_vanishes_to_the_encoder_count(feedback):
    """The paper's eq. 10 (alpha1 > 0), delayed 1.35 ms, read by the 62.5 nm encoder: with
    the exact preview the ramp error is below half a count (the feedback sees only the
    rounding, +-half a count) and the reversal within a count of the interpolation bound;
    feedback alone (RM: its ramp lag v x 1.4 / wn, 0.44 um) and the wrong preview do not."""
    t, e = run_eq10(Feedforward(feedback(), Eq10(A1, A2), TAU + T / 2), linear)
    ramp, rev = windows(t)
    assert np.abs(e[ramp]).max() < COUNT / 2
    assert np.abs(e[rev]).max() < interpolation_bound() + COUNT
    t, e = run_eq10(Feedforward(feedback(), Eq10(A1, A2), -(TAU + T / 2)), linear)
    assert np.abs(e[rev]).max() > DV * T  # the wrong sign: later than feedback alone
    alone = feedback()
    t, e = run_eq10(alone, linear)
    if isinstance(alone, ReferenceModel):  # type 1: a ramp lag of about 1.4 v / wn
        assert np.abs(e[ramp]).max() > 0.8 * 1.4 * LINEAR_SPEED_UM_S / 320.0


def test_without_the_hand_over_the_feedforward_has_no_preview():
    """Not handed ``reference_ahead``, the wrapper differences the references it is given:
    the ramp is still fed forward, but the reversal is met a period late (dv x T at least)."""
    t, e = run_eq10(Feedforward(PI(), Eq10(0.0, A2)), linear, alpha1=0.0, count=0.0,
                    hand_over=False)
    _, rev = windows(t)
    settled = (t > 0.5) & (t < LINEAR_REVERSAL_S - 0.1)  # the start-up's transient decayed
    assert np.abs(e[settled]).max() < 1e-3
    assert np.abs(e[rev]).max() >= DV * T - 1e-9


def test_the_default_preview_is_the_latency_plus_half_a_period():
    ff = Feedforward(PI(period_s=0.005), latency_s=0.00135)
    assert ff.preview_s == pytest.approx(0.00135 + 0.0025)
    assert (ff.ff1, ff.ff2) == (1.0, 1.0)
    with pytest.raises(ValueError, match="ff1"):
        Feedforward(PI(), ff1=-1)


class UserProportional:
    """A user's controller as docs/controllers.md shows one: no period, no tf, no hooks."""

    def __init__(self, kp=0.2):
        self.kp = kp

    def reset(self):
        pass

    def update(self, reference_um, measured_um):
        return self.kp * (reference_um - measured_um)


def test_a_user_controller_composes_with_the_wrappers():
    """Feedforward around a bare user class follows the ramp to the encoder's count (alone
    its proportional loop lags by v alpha2 / kp), and CrossCoupled around two of them runs."""
    alone = UserProportional()
    t, e = run_eq10(alone, linear)
    ramp, _ = windows(t)
    lag = LINEAR_SPEED_UM_S * A2 / alone.kp  # type 1: the ramp's steady error [um]
    assert np.abs(e[ramp]).mean() == pytest.approx(lag, rel=0.2)
    t, e = run_eq10(Feedforward(UserProportional(), Eq10(A1, A2), TAU + T / 2), linear)
    assert np.abs(e[ramp]).max() < COUNT
    cc = CrossCoupled({"x": UserProportional(), "z": UserProportional()}, 1.0)
    x = cc.axis("x")
    x.reset()
    assert math.isfinite(x.update(1.0, 0.0))


# -- cross-coupled contour control --------------------------------------------------------

RADIUS, PERIOD = 20.0, 2.0
W = 2 * np.pi / PERIOD
PATH = {"x": lambda t: RADIUS * np.sin(W * np.asarray(t, float)),
        "z": lambda t: RADIUS * (1 - np.cos(W * np.asarray(t, float)))}
GAINS = {"x": 1.0, "z": 1.6}  # the two axes' plant gains differ [um/s per unit command]
KP = 20.0  # proportional loops: velocity constants kp K = 20 and 32 1/s


class Proportional:
    period_s = T

    def reset(self):
        pass

    def update(self, r, y):
        return KP * (r - y)


def run_circle(controllers, n=800):
    """Two integrator axes y' = K u (K unequal) under ``controllers``, with the loop's
    hand-over (reference ahead, every axis's reading before the updates). Returns the max
    |radial error| and each axis's max |error| after the first half period."""
    for a, c in controllers.items():
        c.reset()
        if hasattr(c, "set_reference_ahead"):
            c.set_reference_ahead(PATH[a])
    y = {"x": 0.0, "z": 0.0}
    t = np.arange(n) * T
    trace = {a: np.zeros(n) for a in y}
    for k in range(n):
        for a in y:
            trace[a][k] = y[a]
        for c in controllers.values():
            if hasattr(c, "observe_axes"):
                c.observe_axes(dict(y))
        u = {a: controllers[a].update(float(PATH[a](t[k])), y[a]) for a in y}
        for a in y:
            y[a] += GAINS[a] * T * u[a]
    late = t > 1.0
    radial = np.hypot(trace["x"], trace["z"] - RADIUS) - RADIUS
    return (np.abs(radial[late]).max(),
            *(np.abs(PATH[a](t[late]) - trace[a][late]).max() for a in ("x", "z")))


@pytest.mark.parametrize("gain", [0.5, 1.0, 3.0])
def test_cross_coupling_cuts_the_contour_error_by_one_over_one_plus_the_gain(gain):
    """Unequal axes lag unequally, which bends the circle: its radial error is the normal
    component of the two lags. Shifting both references along the normal by -gain x the
    estimated contour error divides it by 1 + gain (quasi-statically), while the tangential
    lag, most of each axis's own error, stays."""
    alone = run_circle({"x": Proportional(), "z": Proportional()})
    coupled = run_circle(CrossCoupled({"x": Proportional(), "z": Proportional()},
                                      gain).controllers)
    # the prediction neglects the loops' own response at the circle's frequency: terms of
    # the order of w / (kp K) = 3.14 / 20 = 0.16 of the ratio
    tolerance = W / (KP * min(GAINS.values()))
    assert coupled[0] / alone[0] == pytest.approx(1 / (1 + gain), rel=tolerance)
    for axis_alone, axis_coupled in zip(alone[1:], coupled[1:], strict=True):
        assert axis_coupled > 0.9 * axis_alone  # each axis's own error has not fallen


def test_cross_coupling_at_gain_zero_changes_nothing():
    alone = run_circle({"x": Proportional(), "z": Proportional()})
    coupled = run_circle(CrossCoupled({"x": Proportional(), "z": Proportional()},
                                      0.0).controllers)
    assert coupled == pytest.approx(alone, abs=1e-12)
    with pytest.raises(ValueError, match="two axes"):
        CrossCoupled({"x": Proportional()}, 1.0)


# -- on the machine ---------------------------------------------------------------------

@pytest.mark.slow
def test_on_the_machine_feedforward_cuts_the_reversal_below_feedback_alones_bound(machine):
    """The linear test's reversal: any loop that only reacts errs by dv x T (1 um) there;
    with feedforward the peak at the reversal is below it."""
    from microlathe_sim.experiments.closed_loop import run_trajectory

    ex = run_trajectory("linear", "pi_ff", machine=machine,
                        settings={"ff.drive_curve": False})
    peak = ex.metrics["axes"]["x"]["reversal_max_abs_error_um"]
    assert peak < DV * T
    ex = run_trajectory("linear", "pi", machine=machine)
    assert ex.metrics["axes"]["x"]["reversal_max_abs_error_um"] > DV * T


def test_the_servo_loop_hands_over_the_reference_ahead_and_every_axis_reading(machine):
    """The loop gives ``set_reference_ahead`` the trajectory's own function (also to a
    controller a wrapper holds as ``base``) and calls ``observe_axes`` with both axes'
    readings before the updates of each sample; a controller without them runs as before."""
    from microlathe_sim.experiments.trajectories import circle_x, circle_z
    from microlathe_sim.servo import RunConfig, ServoLoop

    class Probe:
        def __init__(self):
            self.ahead, self.seen = None, []

        def reset(self):
            self.seen.clear()

        def set_reference_ahead(self, f):
            self.ahead = f

        def observe_axes(self, measured):
            self.seen.append(("observe", dict(measured)))

        def update(self, r, y):
            self.seen.append(("update", y))
            return 0.0

    class Wrapper:
        def __init__(self, base):
            self.base = base

        def reset(self):
            self.base.reset()

        def update(self, r, y):
            return self.base.update(r, y)

    probe = Probe()
    loop = ServoLoop(machine, RunConfig(duration_s=0.02))
    loop.run({"x": Wrapper(probe), "z": UserProportional()},
             references={"x": circle_x, "z": circle_z})
    t = np.array([0.0, 0.3, 1.7])
    assert np.allclose(probe.ahead(t), circle_x(t))
    kinds = [k for k, _ in probe.seen]
    assert kinds[:2] == ["observe", "update"] and kinds.count("observe") == kinds.count("update")
    assert set(probe.seen[0][1]) == {"x", "z"}


def test_the_command_line_runs_the_new_controllers_and_refuses_a_coupling_of_one_axis():
    from tests.helpers import microlathe

    out = microlathe("run", "--trajectory", "linear", "--controller", "pi_ff", "--duration",
                     "0.2", "--set", "ff.drive_curve=false", "--set", "ff.ff1=0.9", "--json")
    assert out.returncode == 0, out.stderr
    bad = microlathe("run", "--trajectory", "linear", "--controller", "ccc_pi", check=False)
    assert bad.returncode == 2 and "couples the two axes" in bad.stderr
    assert "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    bad = microlathe("run", "--trajectory", "linear", "--controller", "pi", "--set",
                     "ccc.gain=1", check=False)
    assert bad.returncode == 2 and "ccc_pi" in bad.stderr


def test_a_drive_without_fine_mode_is_fitted_from_its_steps_alone():
    """``drive.fine_threshold_um=0`` (every move a step, a variant of bench_limits.py): the
    drive's curve is fitted from the steps, and its inverse asks for the d whose step makes
    the move (a linear curve of slope 1.2 here: d = move / 1.2 over the command gain)."""
    from microlathe_sim.experiments.drive_curve import fit_drive

    d = np.array([0.3, 0.6, 0.9, 1.2, 1.5])
    model = fit_drive(d, 1.2 * d, command_gain_um=1.32, fine_threshold_um=0.0,
                      full_step_um=1.68)
    assert model.fine_max_move_um == 0.0
    # the NNLS fit of an exactly linear curve: its weights sum to the slope to 1e-9
    assert model.move_um(1.0) == pytest.approx(1.2, rel=1e-6)
    want_um = 0.9
    u = model.command_for(want_um / (model.command_gain_um * model.target_gain))
    assert model.move_um(u * model.command_gain_um) == pytest.approx(want_um, rel=1e-6)


@pytest.mark.slow
def test_compare_runs_the_feedforward_on_every_test_and_the_coupling_on_the_circle(tmp_path):
    from microlathe_sim.experiments.compare import DEFAULT_CONTROLLERS
    from tests.helpers import microlathe, strict_loads

    assert {"pi_ff", "rm_ff", "pi_ff_ilc", "ccc_pi", "ccc_rm"} <= set(DEFAULT_CONTROLLERS)
    # the fast preset: which tests a controller runs does not depend on the physics
    out = microlathe("compare", "--controllers", "pi_ff,ccc_pi", "--periods", "1", "--out",
                     tmp_path / "c", "--workers", "2", "--no-progress", "--json",
                     "--set", "sim.preset=fast", timeout=600)
    runs = strict_loads(out.stdout)["runs"]
    assert {t for t, r in runs.items() if "pi_ff" in r} == {"linear", "step", "sine", "circle"}
    assert {t for t, r in runs.items() if "ccc_pi" in r} == {"circle"}


def test_a_hook_that_raises_is_one_line_naming_the_controller(machine):
    from microlathe_sim.errors import MicrolatheError
    from microlathe_sim.servo import RunConfig, ServoLoop

    class Broken(UserProportional):
        def observe_axes(self, measured):
            raise KeyError("y")

    with pytest.raises(MicrolatheError, match=r"controller Broken raised KeyError in "
                                              r"observe_axes: 'y' at t=0 s"):
        ServoLoop(machine, RunConfig(duration_s=0.02)).run({"x": Broken()})
