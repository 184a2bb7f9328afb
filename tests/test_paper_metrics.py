"""The paper's way of reading its figures: ramp and reversal apart, and the reference rows
(an ideal Hd2 loop, the paper's own ZOH eq. 10 loop) that put the simulator's numbers in scale."""

import numpy as np
import pytest
from scipy import signal

from controllers import PI
from controllers.analysis import ideal_error_um, sampled_loop_error_um, sampled_plant
from microlathe_sim.experiments.closed_loop import ramp_metrics
from microlathe_sim.experiments.trajectories import (
    LINEAR_REVERSAL_S,
    LINEAR_SPEED_UM_S,
    REVERSAL_WINDOW_S,
    TRAJECTORIES,
    reversal_bound_um,
)

T = np.arange(0, 2.5 + 1e-9, 0.005)


def test_the_ramp_and_the_reversal_are_measured_apart():
    """A synthetic error: 0.2 um along the ramps, a 3 um spike 30 ms after the reversal, a
    5 um start-up transient before 0.1 s (left out of both): the metrics read 0.2 and 3."""
    e = np.full(T.shape, 0.2)
    e[T < 0.1 - 1e-9] = 5.0
    spike = np.argmin(np.abs(T - (LINEAR_REVERSAL_S + 0.03)))
    e[spike] = -3.0
    edge = np.argmin(np.abs(T - (LINEAR_REVERSAL_S + REVERSAL_WINDOW_S + 0.01)))
    e[edge] = 0.7  # just outside the window: it belongs to the ramp
    m = ramp_metrics(TRAJECTORIES["linear"], T, e, e / 2, count_um=0.0625)
    assert m["ramp_max_abs_error_um"] == pytest.approx(0.7)
    assert m["reversal_max_abs_error_um"] == pytest.approx(3.0)
    assert m["measured_reversal_max_abs_error_um"] == pytest.approx(1.5)
    assert m["measured_reversal_max_abs_error_counts"] == pytest.approx(1.5 / 0.0625)
    sine = ramp_metrics(TRAJECTORIES["sine"], T, e, e)  # no reversal window: all after 0.1 s
    assert sine["ramp_max_abs_error_um"] == pytest.approx(3.0)
    assert "reversal_max_abs_error_um" not in sine


def test_the_reversal_bound_is_the_velocity_jump_over_one_period():
    # the linear test reverses 100 um/s into -100 um/s: dv = 200 um/s, T = 5 ms -> 1 um
    assert reversal_bound_um(2 * LINEAR_SPEED_UM_S, 0.005) == pytest.approx(1.0)


@pytest.mark.parametrize("omega_n", [200.0, 320.0])
def test_the_ideal_second_order_loop_lags_a_ramp_by_1_4_v_over_wn(omega_n):
    """Hd2 = wn^2 / (s^2 + 1.4 wn s + wn^2): its velocity error constant gives the lag
    1.4 v / wn (0.4375 um at 100 um/s and wn 320) once the transient has died (a few 1/wn)."""
    t = np.linspace(0.0, 1.0, 2001)
    e = ideal_error_um(LINEAR_SPEED_UM_S * t, t, omega_n=omega_n)
    late = t > 0.2
    assert e[late] == pytest.approx(1.4 * LINEAR_SPEED_UM_S / omega_n, rel=1e-4)


def test_the_paper_loop_row_is_the_closed_loop_transfer_function_simulated():
    """PI (linear: no limit, no dead zone) around the ZOH eq. 10 plant, simulated sample by
    sample, equals scipy's dlsim of the closed-loop error transfer E/R = Dc Dg / (Dc Dg + Nc Ng)
    (polynomials in z^-1; the plant has a sample of delay, so u(k) from y(k) is causal)."""
    a1, a2, dt = 6.67e-6, 0.0033, 0.005
    pi = PI(kp=0.235, ki=35.6, period_s=dt)
    r = np.where(T <= LINEAR_REVERSAL_S, LINEAR_SPEED_UM_S * T,
                 LINEAR_SPEED_UM_S * (2 * LINEAR_REVERSAL_S - T))
    got = sampled_loop_error_um(pi, r, alpha1=a1, alpha2=a2, period_s=dt)
    (nc, dc), (ng, dg) = pi.tf(), sampled_plant(alpha1=a1, alpha2=a2, period_s=dt)
    num = np.convolve(dc, dg)
    den = np.polyadd(np.convolve(dc, dg)[::-1], np.convolve(nc, ng)[::-1])[::-1]
    n = max(len(num), len(den))
    num, den = np.pad(num, (0, n - len(num))), np.pad(den, (0, n - len(den)))
    _, want = signal.dlsim((num, den, dt), r)
    assert got == pytest.approx(np.ravel(want), abs=1e-9 * np.max(np.abs(r)))
    assert np.max(np.abs(got[T > 1.4])) < np.max(np.abs(got))  # it settles after the reversal


def test_seed_variants_differ_and_the_spread_holds_each_run():
    """Three seeds: the nominal models and settings, then two variants whose alphas move by at
    most 1 % (each its own draw) with their own noise seeds; the spread of any numbers over
    them is their [min, max] and their median the middle one."""
    from microlathe_sim.experiments.reproduce import SEED_ALPHA_SPREAD, _spread, seed_variant

    ident = {"x": {"alpha1": 6.4e-6, "alpha2": 0.0033}, "z": {"alpha1": 6.9e-6, "alpha2": 0.004}}
    variants = [seed_variant(ident, k, {}) for k in range(3)]
    assert variants[0] == (ident, {})
    seeds = {v[1]["seed"] for v in variants[1:]}
    assert seeds == {1, 2} and all(v[1]["encoder_noise_um"] > 0 for v in variants[1:])
    a1 = [v[0]["x"]["alpha1"] for v in variants]
    assert len(set(a1)) == 3
    assert all(abs(a / a1[0] - 1) <= SEED_ALPHA_SPREAD for a in a1)
    med, rng = _spread([{"axes": {"x": {"e": v}}, "n": v} for v in (3.0, 1.0, 2.0)])
    assert med["axes"]["x"]["e"] == 2.0 and rng["axes"]["x"]["e"] == [1.0, 3.0]
    assert rng["n"] == [1.0, 3.0]


def test_the_claims_table_judges_each_claim_by_its_number():
    """REPORT.md's claims table on a committed reproduce summary: each verdict is one of the
    kinds and follows the number it reads: move RM's ramp error under 0.5 um and PI's
    steady-state error to 0.3 um and those claims turn to reproduced, the conclusion counts
    them."""
    import copy
    import json
    from pathlib import Path

    from microlathe_sim.output.report import claims_table

    root = Path(__file__).resolve().parents[1]
    summary = json.loads((root / "docs/results/reproduce/summary.json").read_text())
    kinds = ("reproduced", "matched by calibration", "missed", "modelled as given",
             "not in this run", "not modelled")
    rows = claims_table(summary)
    assert len(rows) >= 19 and all(r[4].startswith(kinds) for r in rows)
    verdict = {r[1]: r[4] for r in rows}
    changed = copy.deepcopy(summary)
    for run in changed["runs"]:
        if (run["trajectory"], run["controller"]) == ("linear", "rm"):
            run["axes"]["x"]["ramp_max_abs_error_um"] = 0.3
            run.pop("spread", None)
        if (run["trajectory"], run["controller"]) == ("step", "pi"):
            run["axes"]["x"]["steady_state_error_um"] = 0.3
            run.pop("spread", None)
    after = {r[1]: r[4] for r in claims_table(changed)}
    for claim in ("RM following error (read along the ramps)",
                  "PI keeps a larger steady-state error"):
        assert verdict[claim].startswith("missed") and after[claim] == "reproduced", claim
    count = {r[1]: r[3] for r in claims_table(changed)}
    wins = int(count["motion accuracy improved by RM instead of PI"].split()[0])
    assert wins == int({r[1]: r[3] for r in rows}[
        "motion accuracy improved by RM instead of PI"].split()[0]) + 1


def test_the_peak_to_peak_reading_of_the_sine_is_half_its_swing():
    """sine_pp: the paper's "20 um of amplitude" read as peak to peak: a 10 um peak, the same
    period, so half the speed (an ideal loop's lag halves with it)."""
    t = np.linspace(0, 1, 1001)
    pp = TRAJECTORIES["sine_pp"].references("x")["x"](t)
    full = TRAJECTORIES["sine"].references("x")["x"](t)
    assert np.ptp(pp) == pytest.approx(20.0, rel=1e-6) and np.ptp(full) == pytest.approx(40.0)
    assert TRAJECTORIES["sine_pp"].period_s == TRAJECTORIES["sine"].period_s
    lag = ideal_error_um(pp, t, omega_n=320.0)[t > 0.2]
    assert np.max(np.abs(lag)) == pytest.approx(
        0.5 * np.max(np.abs(ideal_error_um(full, t, omega_n=320.0)[t > 0.2])), rel=1e-6)
