"""Disturbance observer (controllers/observer.py) on the linear plant of eq. 10."""

import math

import numpy as np
import pytest

from controllers import DirectForm, ReferenceModel, sampled_plant
from controllers.observer import DisturbanceObserver

A1, A2, DT = 6.67e-6, 0.0033, 0.005


def _hold(ctl, d, n=400):
    """Hold 10 um against a constant input disturbance ``d`` from the start; errors and the
    observer's estimate per sample."""
    num, den = sampled_plant(alpha1=A1, alpha2=A2, period_s=DT)
    plant = DirectForm(num[1:], den)  # step(u[k]) returns y[k+1]
    y, errs, est = 0.0, [], []
    for _ in range(n):
        u = ctl.update(10.0, y)
        errs.append(10.0 - y)
        est.append(getattr(ctl, "d_hat", math.nan))
        y = plant.step(u + d)
    return np.array(errs), np.array(est)


def _rm():
    return ReferenceModel(alpha1=A1, alpha2=A2, omega_n=200.0, discretization="tustin",
                          warn=False)


def test_rm_alone_keeps_the_predicted_offset_and_the_observer_removes_it():
    """Oracle: R(z) at z = 1 from the RM's own transfer function. RM has no integrator, so
    alone it holds e = -d / R(1) against a constant input disturbance d on the integrating
    plant; with the observer (Q(1) = 1) the steady error vanishes and the estimate equals d."""
    d = 0.3
    num, den = _rm().tf()
    r1 = np.sum(num) / np.sum(den)
    alone, _ = _hold(_rm(), d)
    assert alone[-1] == pytest.approx(-d / r1, rel=1e-6)
    w_q = 60.0
    with_dob, est = _hold(DisturbanceObserver(_rm(), q_bandwidth=w_q), d)
    assert abs(with_dob[-1]) < 1e-9 and est[-1] == pytest.approx(d, rel=1e-9)
    # the estimate follows d as Q's first-order step, 1 - exp(-w_q t), from the first motion
    # the observer sees (two samples: the command's sample and the encoder's)
    k = int(round(5 / (w_q * DT)))  # five time constants
    assert est[k + 2] == pytest.approx(d * (1 - math.exp(-5)), rel=0.02)


def test_observer_parameters_are_checked():
    with pytest.raises(ValueError, match="q_bandwidth"):
        DisturbanceObserver(_rm(), q_bandwidth=0.0)
