"""The figures: off-scale peaks marked, the identified model's free run, units on study plots."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy import signal  # noqa: E402

from microlathe_sim.output.figures import free_run_um, mark_off_scale  # noqa: E402


def test_an_off_scale_peak_is_marked_when_and_only_when_it_leaves_the_axis():
    t = np.linspace(0.0, 1.0, 201)
    v = 0.15 * np.sin(2 * np.pi * 3 * t)  # inside +/-0.2
    fig, ax = plt.subplots()
    assert mark_off_scale(ax, t, v, 0.2) == []
    at_edge = v.copy()
    at_edge[50] = 0.2  # on the axis's edge is still on scale
    assert mark_off_scale(ax, t, at_edge, 0.2) == []
    spike = v.copy()
    spike[74] = 2.71  # PI's reversal spike on the linear test, in kind
    spike[75] = 1.9
    (note,) = mark_off_scale(ax, t, spike, 0.2)
    assert note.get_text() == "+2.71 um at 0.37 s (off scale)"
    assert note.xy == (pytest.approx(0.37), 0.2)  # the arrow points at the top edge
    both = spike.copy()
    both[160] = -0.45
    notes = mark_off_scale(ax, t, both, 0.2)
    assert [n.get_text() for n in notes] == ["+2.71 um at 0.37 s (off scale)",
                                             "-0.45 um at 0.8 s (off scale)"]
    plt.close(fig)


@pytest.mark.parametrize("alpha1, alpha2", [(6.67e-6, 0.0033), (2.0e-5, 0.005)])
def test_free_run_is_the_zoh_sampled_eq10_driven_by_the_command(alpha1, alpha2):
    """Oracle: scipy samples G(s) = 1/(alpha1 s^2 + alpha2 s) with a zero-order hold and
    simulates it from rest on the same command (an independent discretisation and solver)."""
    rng = np.random.default_rng(3)
    u = np.repeat(rng.choice([-0.3, 0.3], 40), 5)  # a PRBS-like command, held 5 periods
    dt = 0.005
    num, den, _ = signal.cont2discrete(([1.0], [alpha1, alpha2, 0.0]), dt, method="zoh")
    _, y = signal.dlsim((np.trim_zeros(num.ravel(), "f"), den, dt), u)  # b0 = 0: no lead
    sim = free_run_um(alpha1, alpha2, u, 7.0)
    # float64 recursion against scipy's state space: agreement to 1e-9 of the travel
    np.testing.assert_allclose(sim - 7.0, y.ravel(), atol=1e-9 * np.ptp(y))


def test_study_plots_name_their_units():
    from microlathe_sim.study.plots import unit_of

    assert unit_of("max_abs_error_um") == "um"
    assert unit_of("rm.omega_n") == "rad/s"
    assert unit_of("pzt.stiffness_n_per_m") == "N/m"
    assert unit_of("guide.preload_n") == "N"
    assert unit_of("rm_max_pole_magnitude") == "1"
    assert unit_of("servo.period_s") == "s"


def test_rm_at_the_best_wn_gets_a_panel_only_when_it_is_another_run():
    from microlathe_sim.output.figures import _labels

    def summary(best):
        return {"design": {"rm": {"omega_n_best": best}}}

    assert list(_labels(summary(320.0))) == ["pi", "rm", "rm_tustin"]
    assert "also the scan's best" in _labels(summary(320.0))["rm"]
    assert list(_labels(summary(300.0))) == ["pi", "rm", "rm_best", "rm_tustin"]
