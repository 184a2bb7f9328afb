"""Controllers against theory: eq. 12, discretisations, closed loops on the eq. 10 plant."""

import warnings

import numpy as np
import pytest
from scipy import signal

from controllers import (
    PI,
    ClosedLoopUnstableWarning,
    DirectForm,
    ReferenceModel,
    closed_loop,
    desired_response,
    rm_continuous,
    sampled_plant,
)
from controllers.discrete import freqresp_zinv

A1, A2, WN, D = 6.67e-6, 0.0033, 320.0, 0.005  # the paper's identified model, wn, period


def _rm(**kw):
    kw.setdefault("warn", False)
    return ReferenceModel(**kw)


# -- eq. 11 and eq. 12 ----------------------------------------------------------------------------
def test_rm_continuous_is_eq_11():
    num, den = rm_continuous(alpha1=A1, alpha2=A2, omega_n=WN, order=2)
    np.testing.assert_allclose(num, [WN ** 2 * A1, WN ** 2 * A2])
    np.testing.assert_allclose(den, [1.0, 1.4 * WN])
    # and R G / (1 + R G) = Hd: check at a few frequencies
    s = 1j * np.array([3.0, 50.0, 400.0, 2000.0])
    r = np.polyval(num, s) / np.polyval(den, s)
    g = 1 / (A1 * s ** 2 + A2 * s)
    hn, hd = desired_response(2, WN)
    np.testing.assert_allclose(r * g / (1 + r * g), np.polyval(hn, s) / np.polyval(hd, s),
                               rtol=1e-12)


def test_paper_discretisation_is_eq_12():
    rm = _rm(discretization="paper")
    d1 = 1.4 * WN * D - 1
    d2 = A1 * WN ** 2
    d3 = A2 * WN ** 2 * D - A1 * WN ** 2
    assert d1 == pytest.approx(1.24) and d2 == pytest.approx(0.683008)
    num, den = rm.tf()
    np.testing.assert_allclose(num, [d2, d3], rtol=1e-12)
    np.testing.assert_allclose(den, [1.0, d1], rtol=1e-12)
    # the difference equation u(k) = -d1 u(k-1) + d2 e(k) + d3 e(k-1), run on random errors
    rng = np.random.default_rng(0)
    e = rng.normal(size=40)
    u_prev, e_prev, expected = 0.0, 0.0, []
    for ek in e:
        u = -d1 * u_prev + d2 * ek + d3 * e_prev
        expected.append(u)
        u_prev, e_prev = u, ek
    got = [rm.update(ek, 0.0) for ek in e]
    np.testing.assert_allclose(got, expected, rtol=1e-10)
    # its own pole: z = -d1 = -1.24, outside the unit circle
    assert np.roots(den)[0] == pytest.approx(-1.24)


# -- discretisations against independent computations ----------------------------------------------
W = np.array([1.0, 20.0, 150.0, 400.0, 600.0])  # rad/s, below Nyquist (628)


def _r_of_s(order, s):
    num, den = rm_continuous(alpha1=A1, alpha2=A2, omega_n=WN, order=order)
    return np.polyval(num, s) / np.polyval(den, s)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_tustin_maps_the_prewarped_frequency(order):
    num, den = _rm(order=order, discretization="tustin").tf()
    h = freqresp_zinv(num, den, W, D)
    wa = 2 / D * np.tan(W * D / 2)
    np.testing.assert_allclose(h, _r_of_s(order, 1j * wa), rtol=1e-9)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_backward_difference_substitutes_s(order):
    num, den = _rm(order=order, discretization="backward").tf()
    z = np.exp(1j * W * D)
    np.testing.assert_allclose(freqresp_zinv(num, den, W, D), _r_of_s(order, (1 - 1 / z) / D),
                               rtol=1e-9)


@pytest.mark.parametrize("order", [2, 3])
def test_forward_difference_substitutes_s(order):
    num, den = _rm(order=order, discretization="forward").tf()
    z = np.exp(1j * W * D)
    np.testing.assert_allclose(freqresp_zinv(num, den, W, D), _r_of_s(order, (z - 1) / D),
                               rtol=1e-9)


@pytest.mark.parametrize("order", [2, 3])
def test_zoh_step_response_equals_the_sampled_continuous_one(order):
    num, den = _rm(order=order, discretization="zoh").tf()
    k = np.arange(30)
    _, y_cont = signal.step(rm_continuous(alpha1=A1, alpha2=A2, omega_n=WN, order=order),
                            T=k * D)
    f = DirectForm(num, den)
    y_disc = np.array([f.step(1.0) for _ in k])
    np.testing.assert_allclose(y_disc, y_cont, rtol=1e-6, atol=1e-9 * np.max(np.abs(y_cont)))


@pytest.mark.parametrize("order", [2, 3])
def test_matched_maps_poles_and_keeps_dc_gain(order):
    num, den = _rm(order=order, discretization="matched").tf()
    cn, cd = rm_continuous(alpha1=A1, alpha2=A2, omega_n=WN, order=order)
    np.testing.assert_allclose(np.sort_complex(np.roots(den)),
                               np.sort_complex(np.exp(np.roots(cd) * D)), rtol=1e-9)
    assert np.sum(num) / np.sum(den) == pytest.approx(cn[-1] / cd[-1], rel=1e-9)


def test_improper_and_non_causal_cases_are_refused():
    with pytest.raises(ValueError, match="proper"):
        _rm(order=1, discretization="zoh")
    with pytest.raises(ValueError, match="causal"):
        _rm(order=1, discretization="paper")


# -- closed loops on the linear plant of eq. 10 ---------------------------------------------------
def _loop_step(controller, n, alpha1=A1, alpha2=A2, reference=1.0):
    """Discrete loop: ZOH-sampled plant, controller output held over each period."""
    num, den = sampled_plant(alpha1=alpha1, alpha2=alpha2, period_s=D)
    assert num[0] == 0.0  # strictly proper: y(k) depends on u up to k-1
    plant = DirectForm(num[1:], den)  # so that step(u(k)) returns y(k+1)
    controller.reset()
    y, out, u = 0.0, [], 0.0
    for _ in range(n):
        out.append(y)
        u = controller.update(reference, y)
        y = plant.step(u)  # y(k+1) from u(k): sampled plant has one delay
    return np.array(out)


@pytest.mark.parametrize("method", ["paper", "backward", "tustin", "zoh", "matched"])
def test_rm_loop_follows_hd_step_response(method):
    wn = 40.0  # wn D = 0.2: slow enough for every discretisation to be faithful
    k = np.arange(80)
    y = _loop_step(_rm(omega_n=wn, discretization=method), len(k))
    _, hd = signal.step(desired_response(2, wn), T=k * D)
    assert np.max(np.abs(y - hd)) < 0.06
    assert y[-1] == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("method", ["backward", "tustin", "zoh", "matched"])
def test_stable_rm_at_the_papers_wn_settles_without_error(method):
    y = _loop_step(_rm(discretization=method), 100)
    assert y[-1] == pytest.approx(1.0, abs=1e-6)


def test_analysis_finds_eq_12_unstable_at_wn_320_and_tustin_stable():
    """Eq. 12 at wn = 320 has a closed-loop pole of magnitude ~1.19 (README, controllers);
    Tustin, backward, ZOH and matched give 0.65-0.69; eq. 12 is stable up to about wn = 290."""
    paper = closed_loop(_rm(discretization="paper"))
    assert not paper.stable and paper.max_pole_magnitude == pytest.approx(1.19, abs=0.01)
    for method in ("tustin", "backward", "zoh", "matched"):
        cl = closed_loop(_rm(discretization=method))
        assert cl.stable and 0.64 < cl.max_pole_magnitude < 0.70, method
        assert cl.phase_margin_deg > 30 and cl.gain_margin > 2
    mags = {wn: closed_loop(_rm(omega_n=wn)).max_pole_magnitude for wn in (280, 290, 300)}
    assert mags[280] == pytest.approx(0.89, abs=0.01) and mags[290] < 1 < mags[300]
    # the unstable loop really diverges on the linear plant
    y = _loop_step(_rm(discretization="paper"), 60)
    assert np.max(np.abs(y[-10:] - 1)) > 10


def test_largest_pole_is_the_decay_rate_of_the_simulated_loop():
    rm = _rm(discretization="tustin")
    err = np.abs(_loop_step(rm, 200) - 1.0)
    decay = np.exp(np.polyfit(np.arange(20, 50), np.log(err[20:50]), 1)[0])
    assert decay == pytest.approx(closed_loop(rm).max_pole_magnitude, rel=0.05)


def test_unstable_rm_warns_with_the_largest_pole():
    with pytest.warns(ClosedLoopUnstableWarning, match=r"1\.19"):
        ReferenceModel()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ReferenceModel(discretization="tustin")
        ReferenceModel(omega_n=280.0)


@pytest.mark.parametrize("kwargs, needle", [
    ({"omega_n": -1.0}, "omega_n"), ({"period_s": 0.0}, "period_s"), ({"order": 4}, "order"),
    ({"alpha1": float("nan")}, "alpha1"), ({"discretization": "euler"}, "discretization"),
])
def test_bad_rm_arguments(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        ReferenceModel(**kwargs)


# -- PI --------------------------------------------------------------------------------------------
def test_pi_integral_grows_by_kp_ki_d_e_per_cycle():
    pi = PI(kp=0.3, ki=20.0, period_s=D)
    e = 0.7
    u = [pi.update(e, 0.0) for _ in range(5)]
    np.testing.assert_allclose(np.diff(u), 0.3 * 20.0 * D * e, rtol=1e-12)
    assert u[0] == pytest.approx(0.3 * e + 0.3 * 20.0 * D * e)
    # tf() describes the same linear law
    num, den = pi.tf()
    f = DirectForm(num, den)
    np.testing.assert_allclose([f.step(e) for _ in range(5)], u, rtol=1e-12)


def test_pi_dead_zone_is_subtracted_from_the_error():
    pi = PI(kp=1.0, ki=0.0, dead_zone_um=0.3)
    assert pi.update(0.2, 0.0) == 0.0 and pi.update(-0.29, 0.0) == 0.0
    assert pi.update(1.0, 0.0) == pytest.approx(0.7)
    assert pi.update(-1.0, 0.0) == pytest.approx(-0.7)
    comp = PI(kp=1.0, ki=0.0, dead_band_compensation=0.1)
    assert comp.update(0.5, 0.0) == pytest.approx(0.6)
    assert comp.update(-0.5, 0.0) == pytest.approx(-0.6)
    assert comp.update(0.0, 0.0) == 0.0


def test_pi_integrator_holds_while_saturated():
    pi = PI(kp=0.1, ki=50.0, output_limit=1.0)
    outs = [pi.update(100.0, 0.0) for _ in range(20)]
    assert all(u == 1.0 for u in outs)
    held = pi.integral
    assert held == 0.0  # saturated from the first cycle: never integrated
    # back in the linear range the output responds at once, no wound-up integral to unwind
    assert pi.update(1.0, 0.0) == pytest.approx(0.1 * 1.0 + 0.1 * 50 * D * 1.0)


def test_pi_removes_the_steady_state_error_of_a_step_on_the_linear_plant():
    y = _loop_step(PI(), 600, reference=100.0)
    assert y[-1] == pytest.approx(100.0, abs=1e-6)
    assert closed_loop(PI()).stable


@pytest.mark.parametrize("kwargs", [{"kp": -0.1}, {"ki": -1.0}, {"period_s": -0.005},
                                    {"dead_zone_um": -0.1}, {"output_limit": 0.0}])
def test_bad_pi_arguments(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        PI(**kwargs)


# -- surviving mutants of the mutation run: the properties they broke ------------------------------
def test_symmetric_optimum_has_its_defining_properties():
    """Kessler's symmetric optimum for K/(s(1 + T s)): the open loop crosses 0 dB at
    1/(2T), the geometric mean of the PI zero 1/(4T) and the lag's pole 1/T, with a phase
    margin of atan(2) - atan(1/2) = 36.87 deg. Checked on the loop itself, not the formula."""
    from controllers.pi import symmetric_optimum

    g = symmetric_optimum(alpha1=A1, alpha2=A2, period_s=D)
    T = A1 / A2 + D
    assert g["lag_s"] == pytest.approx(T, rel=1e-12)
    assert g["kp"] == pytest.approx(0.235, rel=2e-3) and g["ki"] == pytest.approx(35.6, rel=2e-3)
    w = 1 / (2 * T)
    s = 1j * w
    loop = g["kp"] * (1 + g["ki"] / s) / (A2 * s * (1 + T * s))
    assert abs(loop) == pytest.approx(1.0, rel=1e-9)
    pm = 180 + np.degrees(np.angle(loop))
    assert pm == pytest.approx(np.degrees(np.arctan(2) - np.arctan(0.5)), abs=1e-6)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_every_order_of_rm_makes_the_loop_equal_to_its_hd(order):
    """R G / (1 + R G) = Hd for eqs. 7, 8 and 9 (ITAE 1.4; 1.75 and 2.15 for order 3)."""
    num, den = rm_continuous(alpha1=A1, alpha2=A2, omega_n=WN, order=order)
    s = 1j * np.array([3.0, 50.0, 400.0, 2000.0])
    r = np.polyval(num, s) / np.polyval(den, s)
    g = 1 / (A1 * s ** 2 + A2 * s)
    itae = {1: [1.0, WN], 2: [1.0, 1.4 * WN, WN ** 2],
            3: [1.0, 1.75 * WN, 2.15 * WN ** 2, WN ** 3]}[order]
    hd = itae[-1] / np.polyval(itae, s)
    np.testing.assert_allclose(r * g / (1 + r * g), hd, rtol=1e-10)


def test_invalid_controller_arguments_are_refused():
    with pytest.raises(ValueError):
        PI(period_s=0.0)
    with pytest.raises(ValueError):
        _rm(omega_n=0.0)
    with pytest.raises(ValueError):
        _rm(alpha2=-1.0)


def test_more_invalid_arguments_are_refused():
    from controllers.pi import symmetric_optimum

    with pytest.raises(ValueError):
        PI(kp=None)
    with pytest.raises(ValueError):
        symmetric_optimum(alpha1=A1, alpha2=A2, period_s=0.0)
    with pytest.raises(ValueError):
        symmetric_optimum(alpha1=A1, alpha2=0.0, period_s=D)
    with pytest.raises(ValueError):
        _rm(output_limit=-1.0)
    with pytest.raises(ValueError):
        _rm(alpha1=0.0)
    assert "output_limit=0.5" in repr(_rm(output_limit=0.5))
