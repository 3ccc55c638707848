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


# --- per-sample validity: magnetometer and gyro ---------------------------------------------
def _field(n, rng):
    return rng.normal([20.0, 0.0, -40.0], 0.5, size=(n, 3))


def test_mag_validity_marks_zero_nonfinite_and_saturated_rows(rng):
    m = _field(20, rng)
    m[2] = 0.0  # dropout
    m[5, 1] = np.nan
    m[7, 2] = -np.inf
    m[9] = [4912.0, 0.0, 0.0]  # one axis at the AK8963 full scale
    m[11] = [-4890.0, 1.0, 1.0]  # within 0.5 % of it
    m[13] = [2000.0, 2000.0, 1000.0]  # Σ|H| ≥ 4912 µT: the chip's HOFL overflow
    m[15] = [0.0, 0.0, 0.15]  # one count, not a dropout
    ok = v.mag_validity(m)
    assert ok.shape == (20,) and ok.dtype == bool
    assert sorted(np.flatnonzero(~ok)) == [2, 5, 7, 9, 11, 13]


def test_mag_validity_full_scale_is_a_parameter(rng):
    m = _field(5, rng)
    m[1] = [1200.0, 0.0, 0.0]  # the 12 gauss range of another magnetometer
    assert v.mag_validity(m)[1]
    assert not v.mag_validity(m, full_scale_ut=1200.0)[1]


def test_mag_validity_stuck_runs_beyond_the_bound(rng):
    m = _field(1000, rng)
    m[100:400] = m[100]  # 300 identical samples: stuck (bound 250)
    m[600:725] = m[600]  # 125 identical samples: an 8 Hz reading held at 1 kHz, believed
    ok = v.mag_validity(m)
    assert not ok[100:400].any()
    assert ok[:100].all() and ok[400:].all()
    assert v.mag_validity(m, stuck_samples=100)[600:725].sum() == 0


def test_mag_validity_of_a_clean_capture_is_all_true(rng):
    assert v.mag_validity(_field(500, rng)).all()
    assert v.mag_validity(np.zeros((0, 3))).shape == (0,)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"full_scale_ut": 0.0}, "full_scale_ut"),
        ({"full_scale_ut": np.nan}, "full_scale_ut"),
        ({"stuck_samples": 0}, "stuck_samples"),
        ({"stuck_samples": 2.5}, "stuck_samples"),
    ],
)
def test_mag_validity_rejects_bad_settings(kwargs, match, rng):
    with pytest.raises(ValueError, match=match):
        v.mag_validity(_field(5, rng), **kwargs)


def test_mag_validity_rejects_a_wrong_shape_and_complex():
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        v.mag_validity(np.ones((4, 2)))
    with pytest.raises(ValueError, match="real numbers"):
        v.mag_validity(np.ones((4, 3), complex))


def test_gyro_clipped_at_the_configured_range():
    fs = np.radians(2000.0)  # 34.9 rad/s
    gyr = np.zeros((6, 3))
    gyr[1, 2] = fs * 32767 / 32768  # the last int16 count: a 40 rad/s spin read as 34.9
    gyr[2, 0] = -fs
    gyr[3, 1] = 0.9 * fs  # fast, not clipped
    gyr[4, 1] = np.nan  # not a clip (as_samples refuses it elsewhere)
    clipped = v.gyro_clipped(gyr, fs)
    assert clipped.tolist() == [False, True, True, False, False, False]
    with pytest.raises(ValueError, match="full_scale_rad_s"):
        v.gyro_clipped(gyr, -1.0)
