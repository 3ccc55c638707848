"""The boundary checks: the compiled scans agree with their plain numpy definitions."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ahrskit import validation as v


def _rows_with_norms(norms, rng):
    """Random directions with the given norms, shape (N, 3)."""
    d = rng.normal(size=(len(norms), 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True) * np.asarray(norms)[:, None]


def test_median_band_by_counts_hand_checked(rng):
    band = (2.0, 40.0)
    assert v._median_norm_in(_rows_with_norms([1.0, 5.0, 50.0], rng), band)  # median 5
    assert not v._median_norm_in(_rows_with_norms([1.0, 1.5, 50.0], rng), band)  # median 1.5
    assert not v._median_norm_in(_rows_with_norms([3.0, 45.0, 50.0], rng), band)  # median 45
    # step 2 sees rows 0 and 2 (norms 1 and 50)
    assert v._norm_band_counts(_rows_with_norms([1.0, 5.0, 50.0, 1.0], rng), 2, *band) == (2, 1, 1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.01, 1000.0), min_size=1, max_size=41).filter(lambda x: len(x) % 2))
def test_median_band_by_counts_equals_numpy_median(norms):
    """For an odd count the counting rule is exactly lo ≤ median ≤ hi."""
    x = _rows_with_norms(norms, np.random.default_rng(len(norms)))
    median = float(np.median(np.linalg.norm(x, axis=1)))
    band = (2.0, 40.0)
    if min(abs(median - band[0]), abs(median - band[1])) > 1e-9 * median:  # not on the edge
        assert v._median_norm_in(x, band) == (band[0] <= median <= band[1])


def test_subsample_is_evenly_spaced():
    n = 3 * v.UNIT_CHECK_SAMPLES + 5
    x = np.zeros((n, 3))
    step = v._subsample_step(n)
    assert step == 3
    x[::step, 0] = 10.0  # only the subsampled rows have a norm in the band
    assert v._median_norm_in(x, (2.0, 40.0))
    assert v._norm_band_counts(x, step, 2.0, 40.0) == (len(range(0, n, step)), 0, 0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_sum_is_not_finite_with_a_bad_value(bad):
    x = np.ones(1001)
    assert np.isfinite(v._sum(x)) and v._sum(x) == 1001.0
    x[517] = bad
    assert not np.isfinite(v._sum(x))


def test_overflowing_sum_of_finite_values_is_accepted():
    x = np.full((10, 3), 1e308)
    assert v.as_samples(x, "acc") is not None  # the exact test decides, not the sum


def test_count_beyond_counts_absolute_values():
    x = np.array([0.0, 35.0, -35.5, 36.0, np.nan, 1.0])
    assert v._count_beyond(x, 35.0) == 2


def test_gyr_in_degrees_is_named_with_its_peak():
    gyr = np.zeros((100, 3))
    gyr[40, 1] = -90.0
    with pytest.raises(ValueError, match=r"gyr reaches 90\.0.*°/s"):
        v.check_units(gyr, np.tile([0.0, 0.0, 9.81], (100, 1)), None)
