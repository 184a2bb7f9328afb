"""controllers.lti against scipy.signal and scipy.linalg themselves (the oracle it replaces to
spare every process scipy.signal's 1.4 s import), on the transfer functions the controllers
meet: eq. 10's plant at the paper's and other alphas, the reference models' Hd and closed
loops at several wn, and a lead-lag with a direct feedthrough."""

import numpy as np
import pytest
from scipy import linalg, signal

from controllers import lti
from controllers.reference_model import desired_response, rm_continuous

PERIOD = 0.005

SYSTEMS = [
    ([1.0], [6.67e-6, 0.0033, 0.0]),           # eq. 10, the paper's alphas
    ([1.0], [2e-5, 0.0012, 0.0]),              # a slower, more lagging plant
    ([1.0], [1e-7, 0.01, 0.0]),                # nearly an integrator (pT = 500)
    (*desired_response(2, 320.0),),           # Hd, second order
    (*desired_response(3, 320.0),),           # third order
    (*desired_response(2, 1500.0),),          # fast: wn D = 7.5
    ([2.0, 3.0, 1.0], [1.0, 5.0, 6.0]),        # proper with direct feedthrough
    ([0.5, 1.0], [1.0, 0.0]),                  # PI-like, a pole at 0
]


def _rel(a, b):
    """Coefficient error relative to the largest coefficient (the polynomials' own scale)."""
    a, b = np.atleast_1d(a).astype(float), np.atleast_1d(b).astype(float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("scale", [1e-3, 0.4, 3.0, 50.0, 4000.0])
def test_expm_equals_scipys(scale):
    rng = np.random.default_rng(int(scale * 10))
    # a general 4 x 4 matrix (norm up to 50: its exponential stays finite) and a companion
    # matrix, the ill-conditioned shape tf2ss makes (wn = scale, damping 0.7, times D)
    a = rng.normal(size=(4, 4)) * min(scale, 50.0) / 4
    comp = np.array([[-2 * 0.7 * scale, -scale ** 2], [1.0, 0.0]]) * PERIOD
    for m in (a, comp):
        want = linalg.expm(m)
        # 1e-11 of the result's scale: double precision's 1e-16 grown by the squarings and by
        # the exponential's own conditioning (about its norm, up to 50 here: measured 2e-12 at
        # most, the companion matrices 5e-15 once balanced); a wrong term or a missed squaring
        # is O(1)
        assert np.max(np.abs(lti.expm(m) - want)) <= 1e-11 * np.max(np.abs(want))


@pytest.mark.parametrize("num, den", SYSTEMS)
def test_tf2ss_and_ss2tf_are_scipys(num, den):
    a, b, c, d = lti.tf2ss(num, den)
    sa, sb, sc, sd = signal.tf2ss(num, den)
    for mine, theirs in ((a, sa), (b, sb), (c, sc), (d, sd)):
        assert np.allclose(mine, theirs, rtol=1e-12, atol=0)
    n, m = lti.ss2tf(a, b, c, d)
    sn, sm = signal.ss2tf(sa, sb, sc, sd)
    assert _rel(n, sn[0]) < 1e-12 and _rel(m, sm) < 1e-12


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")  # scipy's own step
@pytest.mark.parametrize("num, den", SYSTEMS)
def test_zoh_equals_cont2discrete(num, den):
    numd, dend = lti.zoh_tf(num, den, PERIOD)
    snum, sden, _ = signal.cont2discrete((num, den), PERIOD, method="zoh")
    # 1e-12 of the largest coefficient: measured 3e-15 at most (the two expm implementations,
    # Pade and balanced Taylor, agree to about 1e-15 on these); np.poly of the eigenvalues may
    # lose a few digits more on other systems
    assert _rel(dend, sden) < 1e-12
    assert _rel(numd, np.ravel(snum)) < 1e-12
    # and the result is the ZOH equivalent: its step response at the samples equals the
    # continuous step response there (the defining property, checked with scipy.signal.step)
    k = np.arange(40)
    _, y_c = signal.step((num, den), T=k * PERIOD)
    _, (y_d,) = signal.dstep((numd, dend, PERIOD), n=40)
    assert np.max(np.abs(np.ravel(y_d) - y_c)) < 1e-7 * max(np.max(np.abs(y_c)), 1.0)


@pytest.mark.parametrize("num, den", [SYSTEMS[3], SYSTEMS[4], SYSTEMS[6],
                                      rm_continuous(alpha1=6.67e-6, alpha2=0.0033,
                                                    omega_n=320.0, order=2)])
def test_lsim_equals_scipys(num, den):
    t = np.arange(0.0, 0.4 + 1e-9, PERIOD)
    u = np.where(t < 0.1, 100.0 * t, 10.0) + 3.0 * np.sin(40 * t)  # ramp, hold, wiggle
    _, want, _ = signal.lsim((num, den), u, t)
    got = lti.lsim(num, den, u, t)
    # 1e-9 of the response's scale (10 um): far below the 0.1 um the docs print
    assert np.max(np.abs(got - want)) < 1e-9 * np.max(np.abs(want))


def test_a_static_gain_is_its_own_zoh_equivalent():
    """No state: the ZOH of 2 is 2 (scipy.signal returns it as (2 - 2 z^-1) / (1 - z^-1))."""
    numd, dend = lti.zoh_tf([2.0], [1.0], PERIOD)
    snum, sden, _ = signal.cont2discrete(([2.0], [1.0]), PERIOD, method="zoh")
    assert np.polyval(numd, 0.3) / np.polyval(dend, 0.3) == pytest.approx(
        np.polyval(np.ravel(snum), 0.3) / np.polyval(np.ravel(sden), 0.3), rel=1e-12)
    assert np.array_equal(numd, [2.0]) and np.array_equal(dend, [1.0])


def test_lsim_refuses_uneven_times_and_zoh_an_improper_system():
    with pytest.raises(ValueError, match="evenly spaced"):
        lti.lsim([1.0], [1.0, 1.0], np.ones(3), np.array([0.0, 1.0, 3.0]))
    with pytest.raises(ValueError, match="increasing times from 0"):
        lti.lsim([1.0], [1.0, 1.0], np.ones(3), np.array([-1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="increasing times from 0"):
        lti.lsim([1.0], [1.0, 1.0], np.ones(3), np.array([2.0, 1.0, 0.0]))
    with pytest.raises(ValueError, match="improper"):
        lti.zoh_tf([1.0, 0.0, 0.0], [1.0, 1.0], PERIOD)


def test_building_a_reference_model_imports_neither_scipy_signal_nor_optimize():
    import subprocess
    import sys

    code = ("import sys; from controllers import ReferenceModel, PI, closed_loop;"
            "import microlathe_sim.study.worker;"
            "ReferenceModel(period_s=0.005, alpha1=6.67e-6, alpha2=0.0033, omega_n=200.0);"
            "print(sorted(m for m in sys.modules if m.startswith(('scipy.signal',"
            "'scipy.optimize', 'scipy.stats'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]", out.stdout
