"""Kernels added to ``mekf`` for speed: same values as the library functions."""

from __future__ import annotations

import math

import numpy as np

import ahrskit
from ahrskit.filters import mekf
from ahrskit.filters.mekf import layout as K
from ahrskit.filters.mekf.step import step
from ahrskit.filters.small_angles import atan2_right


def test_call_free_atan2_matches_libm():
    """The dip's atan2 (right half-plane) is within 2 ulp of libm, with libm's signed zeros."""
    rng = np.random.default_rng(5)
    x = np.abs(rng.standard_normal(5000)) * 30.0
    y = rng.standard_normal(5000) * 40.0
    x[:1000] *= 1e-3
    y[1000:2000] *= 1e-3
    got = np.array([atan2_right(a, b) for a, b in zip(y, x, strict=True)])
    expected = np.arctan2(y, x)
    assert np.all(np.abs(got - expected) <= 2.0 * np.spacing(np.abs(expected)))
    for a, b in ((0.0, 0.0), (-0.0, 0.0), (-0.0, 2.0), (1.0, 0.0), (-3.0, 0.0), (2.0, 2.0)):
        assert math.copysign(1.0, atan2_right(a, b)) == math.copysign(1.0, math.atan2(a, b))
        assert abs(atan2_right(a, b) - math.atan2(a, b)) <= 2e-16
    assert math.isnan(atan2_right(math.nan, 1.0))
    assert math.isnan(atan2_right(1.0, math.nan))


def test_step_leaves_prior_and_outputs_in_the_buffer():
    """One compiled step for batch and stream: its prior and outputs are buffer slots."""
    g, a, m = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.2, 9.7]), np.array([20.0, 5.0, -40.0])
    est = ahrskit.estimate(np.tile(g, (2, 1)), np.tile(a, (2, 1)), np.tile(m, (2, 1)),
                           rate_hz=100.0, method="mekf")
    b = mekf.work_buffer()
    for _ in range(2):
        step(b, *g, *a, *m, True, 0.01)
    np.testing.assert_array_equal(b[K.B_Q:K.B_Q + 4], est.quat[-1])
    np.testing.assert_array_equal(b[K.B_D + K.D_BIAS:K.B_D + K.D_BIAS + 3],
                                  est.diagnostics["gyr_bias"][-1])
    assert abs(np.linalg.norm(b[K.B_XP:K.B_XP + 4]) - 1.0) < 1e-15
