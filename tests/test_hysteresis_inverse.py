"""The inverse Prandtl-Ishlinskii model (controllers/hysteresis.py) against the machine's own
PZT hysteresis (microlathe_sim/machine/hysteresis.py, an independent implementation)."""

import numpy as np
import pytest

from controllers.hysteresis import HysteresisCompensation, PlayModel
from microlathe_sim.machine.hysteresis import PrandtlIshlinskii


@pytest.mark.parametrize("ratio", [0.05, 0.12, 0.2])
def test_inverse_composed_with_the_model_is_the_identity(ratio):
    """Random monotone moves of the wanted extension: the inverse's output, fed to the
    machine's PZT model (12 % is the PICMA datasheets' open-loop hysteresis), gives the wanted
    extension back to 1e-9 of the swing."""
    half = 1.25e-6
    pzt = PrandtlIshlinskii.for_loop(half, ratio, n=8)
    inverse = PlayModel(pzt.r, pzt.w).inverse()
    rng = np.random.default_rng(7)
    wanted = rng.uniform(-half, half, 500)
    made = np.array([pzt.update(inverse.update(v)) for v in wanted])
    np.testing.assert_allclose(made, wanted, rtol=0, atol=1e-9 * 2 * half)
    # and the hysteresis is real: without the inverse the PZT misses by up to about half the
    # loop's width at mid-swing (ratio x the 2A excursion), i.e. ratio x A
    pzt.reset()
    raw = np.array([pzt.update(v) for v in wanted])
    assert np.max(np.abs(raw - wanted)) > 0.5 * ratio * half


def test_the_inverse_of_the_inverse_is_the_model():
    m = PlayModel([0.0, 0.1, 0.3, 0.6], [0.7, 0.1, 0.1, 0.1])
    back = m.inverse().inverse()
    np.testing.assert_allclose(back.r, m.r, atol=1e-12)
    np.testing.assert_allclose(back.w, m.w, atol=1e-12)


def test_compensation_wraps_a_controller():
    class Constant:
        period_s = 0.005

        def reset(self):
            pass

        def update(self, r, y):
            return r

    model = PlayModel([0.0, 0.2], [0.8, 0.2])
    hc = HysteresisCompensation(Constant(), model)
    for v in (0.5, -0.3, 0.9):
        assert model.update(hc.update(v, 0.0)) == pytest.approx(v, abs=1e-12)
