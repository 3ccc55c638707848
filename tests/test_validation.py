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


def test_mag_validity_stuck_only_while_the_other_sensors_bring_new_data(rng):
    from ahrskit.sample_validity import changed_rows

    m = _field(1000, rng)
    m[100:400] = m[100]
    gyr = rng.normal(0.0, 0.01, (1000, 3))
    gyr[100:400] = gyr[100]  # the whole device frozen there (a noise-free simulation, say)
    ok = v.mag_validity(m, fresh=changed_rows(gyr))
    assert ok.all()  # nothing shows the magnetometer alone stopped
    gyr[250] += 0.001  # one fresh gyro sample inside the run: the magnetometer is stuck
    ok = v.mag_validity(m, fresh=changed_rows(gyr))
    assert not ok[100:400].any() and ok[:100].all() and ok[400:].all()
    with pytest.raises(ValueError, match="fresh must have shape"):
        v.mag_validity(m, fresh=np.ones(10, bool))


def test_estimate_of_noise_free_constant_samples_uses_the_field():
    import ahrskit

    n = 600  # more than MAG_STUCK_SAMPLES identical rows in every sensor
    gyr, acc = np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1))
    mag = np.tile([20.0, 0.0, -40.0], (n, 1))  # x to magnetic north
    est = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method="paper-ekf")
    assert not est.mag_skipped.any()
    assert abs((est.heading_deg[-1] + 180.0) % 360.0 - 180.0) < 1.0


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


# --- units and rates from the physics -----------------------------------------------------
DEG_PER_RAD = 180.0 / np.pi


def _slow_motion(rng, n=3000, rate_hz=100.0, amplitude_rad_s=0.15):
    """Slow tumbling (peak ≲ 1 rad/s, i.e. ≲ 57 °/s: under the 35 rad/s magnitude check
    when read in °/s) with MPU9250-like noise, in rad/s, m/s² and µT."""
    from tests._motion import ideal_imu, integrate_body_rates, smooth_rates

    dt = 1.0 / rate_hz
    gyr = smooth_rates(n, dt, rng, amplitude_rad_s=amplitude_rad_s)
    acc, mag = ideal_imu(integrate_body_rates(np.array([1.0, 0, 0, 0]), gyr, dt))
    gyr = gyr + rng.normal(0.0, 0.01 * np.radians(1.0) * np.sqrt(rate_hz), gyr.shape)
    acc = acc + rng.normal(0.0, 0.03, acc.shape)
    return gyr, acc, mag, dt


def test_gravity_comparison_of_slow_motion_in_rad_s_agrees(rng):
    gyr, acc, _, dt = _slow_motion(rng)
    c = v.compare_gyro_with_gravity(gyr, acc, dt)
    assert c.n_turning >= v.MOTION_MIN_WINDOWS
    assert 0.8 < c.ratio < 1.25
    v.check_units(gyr, acc, None, dt_s=dt)  # no error


def test_slow_motion_in_degrees_is_named_with_its_factor(rng):
    gyr, acc, mag, dt = _slow_motion(rng)
    deg = gyr * DEG_PER_RAD
    assert np.abs(deg).max() < v.MAX_GYRO_RAD_S  # the magnitude check alone passes it
    c = v.compare_gyro_with_gravity(deg, acc, dt)
    assert 45 < c.ratio < 70
    with pytest.raises(ValueError, match=r"gyr looks like °/s \(rotation .*× the accelerometer"):
        v.check_units(deg, acc, mag, dt_s=dt)
    v.check_units(deg, acc, mag)  # without periods only the magnitudes are judged


def test_wrong_rate_is_named_by_the_gravity_comparison(rng):
    gyr, acc, _, dt = _slow_motion(rng)
    with pytest.raises(ValueError, match=r"periods are .*× too long.*rate_hz"):
        v.check_units(gyr, acc, None, dt_s=dt * 10.0)  # rate_hz 10 given for 100 Hz data


def test_linear_acceleration_without_rotation_is_not_a_unit_slip(rng):
    """A vehicle's push tilts the specific force, the gyro rightly reads nothing (ratio ~0):
    not judged (tests/test_mekf.py's external-acceleration scenario)."""
    n, dt = 3000, 0.01
    t = np.arange(n) * dt
    acc = np.tile([0.0, 0.0, 9.81], (n, 1)) + rng.normal(0.0, 0.03, (n, 3))
    acc[(t > 5) & (t < 15), 0] += 2.0 * np.sin(np.pi * t[(t > 5) & (t < 15)])  # 0.5 Hz sway
    gyr = rng.normal(0.0, np.radians(0.01) * 10.0, (n, 3))
    c = v.compare_gyro_with_gravity(gyr, acc, dt)
    assert c.n_turning >= v.MOTION_MIN_WINDOWS and c.ratio < 0.2
    v.check_units(gyr, acc, None, dt_s=dt)


def test_still_recording_in_degrees_is_caught_by_its_noise(rng):
    """Still, the accelerometer shows gravity fixed: a °/s gyro read as rad/s is 57× noisier
    than any MEMS gyro (here MPU9250-like 0.01 °/s/√Hz at 100 Hz, bias 0.3 °/s)."""
    n, dt = 3000, 0.01
    gyr = np.radians(0.3) + rng.normal(0.0, np.radians(0.01) * 10.0, (n, 3))
    acc = np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.03, (n, 3))
    c = v.compare_gyro_with_gravity(gyr, acc, dt)
    assert c.n_still > 100 and np.degrees(c.still_noise_rad_s_sqrt_hz) == pytest.approx(
        0.01, rel=0.1
    )
    v.check_units(gyr, acc, None, dt_s=dt)
    with pytest.raises(ValueError, match=r"gyr looks like °/s .*noisy while the accelerometer"):
        v.check_units(gyr * DEG_PER_RAD, acc, None, dt_s=np.full(n, dt))
    # synthetic noise far beyond a MEMS gyro's, but no drift across gravity: not judged
    noisy = rng.normal(0.0, 0.05, (n, 3))  # 0.29 °/s/√Hz at 100 Hz (tests/test_record.py)
    assert np.degrees(v.compare_gyro_with_gravity(noisy, acc, dt).still_noise_rad_s_sqrt_hz) > 0.1
    v.check_units(noisy, acc, None, dt_s=dt)


def test_still_recording_in_degrees_with_a_small_bias_is_caught_by_its_wobble(rng):
    """Bias 0.05 °/s across gravity: read as rad/s 0.05 rad/s, under the drift bound 0.15 —
    but the accelerometer does not see the wobble the gyro reports (ratio ≈ 0.4 in rad/s for
    these noise densities, ×57.3 in °/s)."""
    n, dt = 3000, 0.01
    gyr = np.radians([0.04, 0.03, 0.02]) + rng.normal(0.0, np.radians(0.01) * 10.0, (n, 3))
    acc = np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.03, (n, 3))
    c = v.compare_gyro_with_gravity(gyr, acc, dt)
    assert c.n_wobble >= 20 and 0.2 < c.still_wobble_ratio < 0.8
    v.check_units(gyr, acc, None, dt_s=dt)
    deg = v.compare_gyro_with_gravity(gyr * DEG_PER_RAD, acc, dt)
    assert deg.still_drift_rad_s < v.MAX_STILL_DRIFT_RAD_S  # the drift bound alone passes it
    assert deg.still_wobble_ratio == pytest.approx(c.still_wobble_ratio * DEG_PER_RAD, rel=1e-9)
    with pytest.raises(ValueError, match=r"gyr looks like °/s .*wobbles across it.*π/180"):
        v.check_units(gyr * DEG_PER_RAD, acc, None, dt_s=dt)


def test_too_short_or_undecided_recordings_pass(rng):
    gyr, acc, _, dt = _slow_motion(rng, n=30)
    assert v.compare_gyro_with_gravity(gyr, acc, dt).n_turning == 0
    v.check_units(gyr * DEG_PER_RAD, acc, None, dt_s=dt)  # too little to decide


def test_broad_excerpt_in_degrees_is_caught(data_dir):
    from ahrskit.io import load

    rec = load(data_dir / "broad_excerpt.hdf5")
    dt = 1.0 / rec.rate_hz
    v.check_units(rec.gyr, rec.acc, rec.mag, dt_s=dt)
    with pytest.raises(ValueError, match="gyr looks like °/s"):
        v.check_units(rec.gyr * DEG_PER_RAD, rec.acc, rec.mag, dt_s=dt)


def _broad_trials(broad_dir):
    from ahrskit.io import load

    return [load(p) for p in sorted(broad_dir.iterdir()) if p.suffix in (".hdf5", ".mat")]


@pytest.fixture(scope="module")
def broad_trials():
    """The 12 BROAD trials, loaded once for the tests of this module that are marked broad."""
    from tests.conftest import BROAD_DIR

    return _broad_trials(BROAD_DIR)


@pytest.mark.broad
def test_no_real_broad_trial_in_rad_s_is_refused(broad_trials):
    for rec in broad_trials:
        v.check_units(rec.gyr, rec.acc, rec.mag, dt_s=1.0 / rec.rate_hz)
        n = int(35 * rec.rate_hz)
        v.check_units(rec.gyr[:n], rec.acc[:n], rec.mag[:n], dt_s=1.0 / rec.rate_hz)


@pytest.mark.broad
def test_first_35_s_of_every_broad_trial_in_degrees_raises_for_every_method(broad_trials):
    """Trials 15, 33 and 35 start still with a gyro bias too small for the drift bound: their
    wobble gives them away (``benchmarks/units_check.py``). ``estimate`` checks the units
    before it runs a filter, so every method costs one check."""
    import ahrskit
    from ahrskit.filters import method_names

    for rec in broad_trials:
        n = int(35 * rec.rate_hz)
        deg = rec.gyr[:n] * DEG_PER_RAD
        if rec.name[:2] in ("15", "33", "35"):  # still: the magnitudes pass them
            assert np.abs(deg).max() < v.MAX_GYRO_RAD_S, rec.name
        for method in method_names():
            with pytest.raises(ValueError, match=r"gyr looks like °/s.*multiply by π/180"):
                ahrskit.estimate(deg, rec.acc[:n], rec.mag[:n], rate_hz=rec.rate_hz,
                                 method=method)


def _first_35_s_in_degrees(broad_dir):
    from ahrskit.io import load

    rec = load(broad_dir / "02_undisturbed_slow_rotation_B.hdf5")
    n = int(35 * rec.rate_hz)
    deg = rec.gyr[:n] * DEG_PER_RAD
    assert np.abs(deg).max() < v.MAX_GYRO_RAD_S  # the magnitude check alone passes it
    return deg, rec.acc[:n], rec.mag[:n], rec.rate_hz


@pytest.mark.broad
def test_first_35_s_of_a_broad_trial_in_degrees_is_caught(broad_dir):
    deg, acc, mag, rate_hz = _first_35_s_in_degrees(broad_dir)
    with pytest.raises(ValueError, match=r"gyr looks like °/s.*multiply by π/180"):
        v.check_units(deg, acc, mag, dt_s=1.0 / rate_hz)


@pytest.mark.broad
@pytest.mark.parametrize("method", __import__("ahrskit.filters").filters.method_names())
def test_first_35_s_of_a_broad_trial_in_degrees_raises_for_every_method(broad_dir, method):
    """The probe: the still start of a BROAD trial in °/s gave 62.4° of error (paper-ekf)."""
    import ahrskit

    deg, acc, mag, rate_hz = _first_35_s_in_degrees(broad_dir)
    with pytest.raises(ValueError, match=r"gyr looks like °/s.*multiply by π/180"):
        ahrskit.estimate(deg, acc, mag, rate_hz=rate_hz, method=method)


# --- scalars: rates, parameters, dtypes -----------------------------------------------------
@pytest.mark.parametrize(
    ("rate", "match"),
    [
        (1e-300, "below any IMU"),
        (0.01, "below any IMU"),
        (1e12, "beyond any IMU"),
        (True, "a number in Hz"),
        (np.True_, "a number in Hz"),
        (100 + 0j, "a number in Hz"),
        ("100", "a number in Hz"),
        (-5.0, "positive"),
        (np.nan, "positive"),
    ],
)
def test_rate_outside_what_an_imu_produces_is_refused(rate, match):
    with pytest.raises(ValueError, match=match):
        v.check_rate(rate)


@pytest.mark.parametrize("rate", [0.1, 100, np.float32(286.0), np.int64(1000), 100_000.0])
def test_rates_an_imu_produces_are_accepted(rate):
    assert v.check_rate(rate) == float(rate)


@pytest.mark.parametrize("value", [np.float32(0.1), np.float64(2.0), np.int32(3), 1e100])
def test_check_positive_accepts_numpy_scalars(value):
    v.check_positive({"tau_s": value})


@pytest.mark.parametrize(
    ("value", "match"),
    [(1e300, "beyond any physical"), (True, "positive finite"), (0.0, "positive finite")],
)
def test_check_positive_refuses(value, match):
    with pytest.raises(ValueError, match=match):
        v.check_positive({"tau_s": value})


@pytest.mark.parametrize("method", ["mekf", "paper-ekf"])
def test_a_huge_parameter_is_a_value_error_not_an_overflow(method):
    import ahrskit

    n = 50
    gyr, acc = np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1))
    name = {"mekf": "gyr_noise_rad_s_sqrt_hz", "paper-ekf": None}[method]
    if name is None:
        from ahrskit.filters import get_method, make_params

        p = make_params(get_method(method), None)
        name = next(
            f for f, x in vars(p).items() if isinstance(x, float) and not isinstance(x, bool)
        )
    with pytest.raises(ValueError, match="beyond any physical"):
        ahrskit.estimate(gyr, acc, rate_hz=100.0, method=method, **{name: 1e300})


@pytest.mark.parametrize(
    ("x", "match"),
    [
        (np.ones((4, 3), complex), "complex"),
        ([[1 + 1j, 0, 0]], "complex"),
        (np.ones((4, 3), bool), "boolean"),
        ([[True, False, True]], "boolean"),
    ],
)
def test_complex_and_boolean_samples_are_refused(x, match):
    with pytest.raises(ValueError, match=match):
        v.as_samples(x, "gyr")


def test_peak_just_beyond_the_limit_reads_beyond_it():
    gyr = np.zeros((10, 3))
    gyr[3, 0] = 35.04
    with pytest.raises(ValueError, match=r"gyr reaches 35\.04, beyond"):
        v.check_units(gyr, np.tile([0.0, 0.0, 9.81], (10, 1)), None)


@pytest.mark.parametrize(
    ("scale", "match"),
    [
        (10.0, r"mG\? divide by 10"),  # 44.7 µT read in mG: 447
        (1 / 0.15, r"raw AK8963 counts"),  # 16-bit counts: 298
        (1000.0, r"nT\? divide by 1000"),
        (0.01, r"gauss\? multiply by 100"),
    ],
)
def test_magnetometer_unit_slips_are_named(scale, match):
    n = 100
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    mag = np.tile([20.0, 0.0, -40.0], (n, 1)) * scale
    with pytest.raises(ValueError, match=match):
        v.check_units(np.zeros((n, 3)), acc, mag)


def test_live_param_with_a_misspelled_method_is_refused():
    """The probe: ``live --param mkef.x=1`` was silently ignored."""
    from ahrskit.cli import live

    with pytest.raises(ValueError, match=r"no method 'mkef'; known methods: .*mekf"):
        live.method_overrides("mekf", ["mkef.gyr_noise_rad_s_sqrt_hz=1"])
    assert live.method_overrides("mekf", ["paper-ekf.sigma_gyr=0.5"]) == {}
