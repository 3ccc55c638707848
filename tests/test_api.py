"""Public API: shapes, conventions, clear errors for bad input, the stream contract."""

import copy
import pickle

import numpy as np
import pytest

import ahrskit
from ahrskit import Estimator, estimate


def _still(n=50):
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    return np.zeros((n, 3)), acc, np.tile([0.0, 20.0, -40.0], (n, 1))


def test_estimate_shapes_and_fields():
    gyr, acc, mag = _still()
    est = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0)
    assert est.quat.shape == (50, 4) and est.euler.shape == (50, 3)
    assert est.method == "mekf" and est.frame == "ENU"  # the default method
    assert np.allclose(est.quat[-1], [1, 0, 0, 0], atol=1e-6)
    assert set(est.diagnostics) >= {"gyr_bias", "rest", "mag_disturbed", "sigma_att"}
    assert np.allclose(est.t_s, np.arange(50) / 100.0)
    paper = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method="paper-ekf")
    assert set(paper.diagnostics) >= {"acc_roll", "acc_pitch", "mag_yaw", "sigma_att"}


def test_ned_output():
    gyr, acc, mag = _still()
    enu = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0)
    ned = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, frame="NED")
    # flat, face up, x east: in NED (body x-forward, y-right, z-down) yaw 90°, roll 0
    assert np.allclose(ned.euler_deg[-1], [0.0, 0.0, 90.0], atol=1e-4)
    assert np.allclose(enu.euler_deg[-1], [0.0, 0.0, 0.0], atol=1e-4)
    assert np.allclose(ned.heading_deg, enu.heading_deg, atol=1e-9)
    assert not np.allclose(enu.quat, ned.quat)
    stream = ahrskit.Estimator(rate_hz=100.0, frame="NED")
    assert np.allclose(stream.update(gyr[0], acc[0], mag[0]), ned.quat[0])


def test_timestamps_equal_rate():
    gyr, acc, mag = _still()
    a = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0)
    b = ahrskit.estimate(gyr, acc, mag, t_s=np.arange(50) / 100.0)
    assert np.allclose(a.quat, b.quat)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gyr": np.zeros((5, 2))}, r"gyr must have shape \(N, 3\)"),
        ({"acc": np.zeros((4, 3))}, "lengths must match"),
        ({"gyr": np.full((50, 3), np.nan)}, "NaN"),
        ({"gyr": np.full((50, 3), 90.0)}, "°/s"),
        ({"acc": np.tile([0, 0, 1.0], (50, 1))}, "g"),
        ({"mag": np.tile([0, 0.2, -0.4], (50, 1))}, "µT"),
        ({"method": "kalman"}, "unknown method 'kalman'"),
        ({"preset": "fast"}, "no preset 'fast'"),
        ({"gyro_noise": 1.0}, "unknown parameter"),
        ({"rate_hz": -5.0}, "positive"),
        ({"rate_hz": None}, "exactly one of rate_hz"),
        ({"rate_hz": None, "t_s": np.r_[0.0, 0.02, 0.01, np.arange(3, 50) / 100]},
         "increase strictly"),
        ({"frame": "NWU"}, "unknown earth frame"),
    ],
)
def test_bad_input_raises_clear_value_error(kwargs, message):
    gyr, acc, mag = _still()
    args = {"gyr": gyr, "acc": acc, "mag": mag, "rate_hz": 100.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        ahrskit.estimate(args.pop("gyr"), args.pop("acc"), args.pop("mag"), **args)


def test_streaming_bad_input():
    est = ahrskit.Estimator(rate_hz=100.0)
    with pytest.raises(ValueError, match="shape"):
        est.update([0.0, 0.0], [0.0, 0.0, 9.8])
    with pytest.raises(ValueError, match="dt"):
        est.update([0.0, 0.0, 0.0], [0.0, 0.0, 9.8], dt=0.0)
    with pytest.raises(ValueError, match="rate_hz"):
        ahrskit.Estimator(rate_hz=0.0)


def test_without_magnetometer_yaw_is_gyro_only():
    n = 200
    gyr = np.tile([0.0, 0.0, 0.1], (n, 1))
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    est = ahrskit.estimate(gyr, acc, rate_hz=100.0, method="paper-ekf")
    assert est.euler[-1, 2] == pytest.approx(0.1 * n / 100.0, rel=1e-9)
    assert np.all(np.isnan(est.diagnostics["mag_yaw"]))


@pytest.mark.parametrize(("scale", "fix"), [(1e3, r"milliseconds\? divide by 1000"),
                                            (1e6, r"microseconds\? divide by 1e6"),
                                            (1e9, r"nanoseconds\? divide by 1e9")])
def test_timestamps_in_another_unit_name_the_fix(scale, fix):
    gyr, acc, mag = _still()
    with pytest.raises(ValueError, match=fix):
        ahrskit.estimate(gyr, acc, mag, t_s=np.arange(50) / 100.0 * scale)
    if scale == 1e3:
        with pytest.raises(ValueError, match=r"median step 10\.0: milliseconds\? divide by 1000"):
            ahrskit.estimate(gyr, acc, mag, t_s=np.arange(50) * 10.0)


def test_datetime64_timestamps_are_seconds_since_the_first():
    gyr, acc, mag = _still()
    stamps = np.datetime64("2026-12-16T17:00:00") + np.arange(50) * np.timedelta64(10, "ms")
    est = ahrskit.estimate(gyr, acc, mag, t_s=stamps)
    assert np.allclose(est.t_s, np.arange(50) / 100.0, atol=1e-12)
    assert np.allclose(est.quat, ahrskit.estimate(gyr, acc, mag, rate_hz=100.0).quat)
    with pytest.raises(ValueError, match="NaT"):
        ahrskit.estimate(gyr, acc, mag, t_s=np.r_[stamps[:-1], np.datetime64("NaT")])
# --- the stream contract: every method, the same checks, copies, blocks, diagnostics -------

STREAMING = ("paper-ekf", "paper-ekf-6d", "paper-ekf-bias", "mekf", "mekf-6d")


def _motion(n=120, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    gyr = np.c_[0.3 * np.sin(t), 0.2 * np.cos(2 * t), 0.1 + 0 * t] + rng.normal(0, 0.01, (n, 3))
    acc = np.array([0.3, -0.2, 9.7]) + rng.normal(0, 0.05, (n, 3))
    mag = np.array([18.0, 5.0, -40.0]) + rng.normal(0, 0.3, (n, 3))
    return gyr, acc, mag


@pytest.mark.parametrize("method", STREAMING)
def test_every_method_rejects_a_nan_sample_the_same_way(method):
    gyr, acc, mag = _motion(5)
    est = Estimator(method, rate_hz=100.0)
    est.update(gyr[0], acc[0], mag[0])
    before = np.asarray(est.get_state())
    for g, a, m, name in ((np.array([np.nan, 0, 0]), acc[1], mag[1], "gyr"),
                          (gyr[1], np.array([0, np.inf, 9.8]), mag[1], "acc")):
        with pytest.raises(ValueError, match=f"{name} contains NaN or inf"):
            est.update(g, a, m)
    assert np.array_equal(np.asarray(est.get_state()), before)
    with pytest.raises(ValueError, match="shape"):
        est.update(np.zeros(4), acc[1], mag[1])
    q = est.update(gyr[1], acc[1], mag[1])
    assert np.all(np.isfinite(q))


@pytest.mark.parametrize("method", STREAMING)
def test_copy_and_pickle_continue_exactly_and_leave_the_original(method):
    gyr, acc, mag = _motion(60)
    est = Estimator(method, rate_hz=100.0)
    for k in range(30):
        est.update(gyr[k], acc[k], mag[k])
    twin = copy.deepcopy(est)
    thawed = pickle.loads(pickle.dumps(est))
    ref = np.array([est.update(gyr[k], acc[k], mag[k]) for k in range(30, 60)])
    for other in (twin, thawed):
        got = np.array([other.update(gyr[k], acc[k], mag[k]) for k in range(30, 60)])
        assert np.array_equal(got, ref)
    # the copies' updates did not move the original
    again = copy.deepcopy(twin)
    assert np.array_equal(np.asarray(again.get_state()), np.asarray(twin.get_state()))
    assert np.array_equal(np.asarray(est.get_state()), np.asarray(twin.get_state()))


@pytest.mark.parametrize("method", STREAMING)
def test_update_block_equals_update_and_carries_state(method):
    gyr, acc, mag = _motion(90)
    one = Estimator(method, rate_hz=100.0)
    ref = np.array([one.update(gyr[k], acc[k], mag[k]) for k in range(90)])
    blocks = Estimator(method, rate_hz=100.0)
    got = np.vstack([blocks.update_block(gyr[i:i + 40], acc[i:i + 40], mag[i:i + 40])
                     for i in range(0, 90, 40)])
    assert np.array_equal(got, ref)
    assert np.array_equal(np.asarray(blocks.get_state()), np.asarray(one.get_state()))
    d1, d2 = one.diagnostics, blocks.diagnostics
    assert d1.keys() == d2.keys()
    for k in d1:
        np.testing.assert_array_equal(d1[k], d2[k])
    with pytest.raises(ValueError, match="NaN"):
        blocks.update_block(np.full((2, 3), np.nan), acc[:2], mag[:2])


@pytest.mark.parametrize("method", STREAMING)
def test_diagnostics_are_named_as_in_the_batch_and_the_glossary(method):
    from ahrskit.filters.glossary import GLOSSARY

    gyr, acc, mag = _motion(20)
    est = Estimator(method, rate_hz=100.0)
    for k in range(20):
        est.update(gyr[k], acc[k], mag[k])
    batch = estimate(gyr, acc, mag, rate_hz=100.0, method=method).diagnostics
    assert est.diagnostics.keys() == batch.keys()
    for name, value in est.diagnostics.items():
        assert np.shape(value) == GLOSSARY[name].shape
        np.testing.assert_array_equal(value, batch[name][-1])


def test_every_registered_diagnostic_is_in_the_glossary():
    from ahrskit.filters import METHOD_MODULES, get_method
    from ahrskit.filters.glossary import GLOSSARY

    for name in METHOD_MODULES:
        try:
            spec = get_method(name)
        except ImportError:  # an optional peer library that is not installed
            continue
        assert set(spec.diagnostics) <= set(GLOSSARY), (name, spec.diagnostics)


def test_named_state_round_trip():
    gyr, acc, mag = _motion(40)
    est = Estimator("mekf", rate_hz=100.0)
    for k in range(20):
        est.update(gyr[k], acc[k], mag[k])
    state = est.get_state()
    assert state["gyr_bias"].shape == (3,) and state["cov"].shape == (8, 8)
    named = {k: np.array(v) for k, v in state.items()}  # a plain mapping restores too
    other = Estimator("mekf", rate_hz=100.0)
    other.set_state(named)
    assert np.array_equal(other.update(gyr[20], acc[20], mag[20]),
                          est.update(gyr[20], acc[20], mag[20]))
    with pytest.raises(ValueError, match="missing"):
        other.set_state({"quat": [1, 0, 0, 0]})


def test_equal_dtype_objects_take_the_fast_path():
    """Arrays from scipy.io.loadmat have a float64 dtype that is not numpy's singleton."""
    import io

    import scipy.io

    gyr, acc, mag = _motion(10)
    f = io.BytesIO()
    scipy.io.savemat(f, {"g": gyr, "a": acc, "m": mag})
    f.seek(0)
    mat = scipy.io.loadmat(f)
    assert mat["g"].dtype is not np.dtype(np.float64)
    est, ref = Estimator("mekf", rate_hz=100.0), Estimator("mekf", rate_hz=100.0)
    fallback = est._update_any
    calls = []
    est._update_any = lambda *a: calls.append(a) or fallback(*a)
    est._start(est._stream)  # rebind the fast path with the counting fallback
    for k in range(10):
        assert np.array_equal(est.update(mat["g"][k], mat["a"][k], mat["m"][k]),
                              ref.update(gyr[k], acc[k], mag[k]))
    assert not calls


@pytest.mark.parametrize("method", ["paper-ekf", "paper-ekf-bias", "mekf-6d"])
def test_without_diagnostics_the_same_quaternions_in_chunks(method, monkeypatch):
    from ahrskit.filters import base

    gyr, acc, mag = _motion(50)
    full = estimate(gyr, acc, mag, rate_hz=100.0, method=method)
    monkeypatch.setattr(base, "CHUNK", 7)  # chunks of 7 samples, the state carried
    lean = estimate(gyr, acc, mag, rate_hz=100.0, method=method, diagnostics=False)
    assert lean.diagnostics == {}
    assert np.array_equal(lean.quat, full.quat)
