"""ahrskit._fastmath: accuracy against numpy on 10⁶ points, IEEE edge cases, Python fallback."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from ahrskit._fastmath import SINCOS_MAX_ARG, fast_asin, fast_atan2, fast_sincos, fma
from ahrskit._jit import njit


@njit(error_model="numpy")
def _sincos_many(x, s, c):
    for i in range(x.shape[0]):
        s[i], c[i] = fast_sincos(x[i])


@njit(error_model="numpy")
def _atan2_many(y, x, out):
    for i in range(x.shape[0]):
        out[i] = fast_atan2(y[i], x[i])


@njit(error_model="numpy")
def _asin_many(x, out):
    for i in range(x.shape[0]):
        out[i] = fast_asin(x[i])


def _ulps(value, reference):
    """|value − reference| in units of the last place of the reference (ulp(0) = tiny)."""
    return np.abs(value - reference) / np.spacing(np.maximum(np.abs(reference), 1e-300))


def test_sincos_matches_numpy_on_a_million_points():
    rng = np.random.default_rng(1)
    x = np.concatenate([
        rng.uniform(-4 * np.pi, 4 * np.pi, 900_000),
        rng.uniform(-SINCOS_MAX_ARG, SINCOS_MAX_ARG, 100_000) * 0.999,
        np.arange(-64, 65) * (np.pi / 4),  # the reduction boundaries
        np.nextafter(np.pi / 4, [0.0, 4.0]),
    ])
    s, c = np.empty_like(x), np.empty_like(x)
    _sincos_many(x, s, c)
    for value, reference in ((s, np.sin(x)), (c, np.cos(x))):
        err = np.abs(value - reference)
        small = np.abs(x) <= 4 * np.pi
        assert np.max(err[small]) <= 2.3e-16  # ≤ 1 ulp of 1 absolute near zeros of sin/cos
        assert np.max(err) <= 1e-15 * max(1.0, 1e-10 * SINCOS_MAX_ARG)
        big = np.abs(reference) > 1e-3
        assert np.max(err[big & small] / np.abs(reference[big & small])) <= 4e-16  # ≤ 2 ulp


def test_sincos_edge_cases():
    assert fast_sincos(0.0) == (0.0, 1.0)
    s, c = fast_sincos(-0.0)
    assert s == 0.0 and math.copysign(1.0, s) == -1.0 and c == 1.0
    assert fast_sincos(1e-300) == (1e-300, 1.0)
    for bad in (math.inf, -math.inf, math.nan, 2 * SINCOS_MAX_ARG):
        assert all(math.isnan(v) for v in fast_sincos(bad))
    s, c = fast_sincos(np.pi / 2)
    assert c == pytest.approx(6.123233995736766e-17, abs=2e-16) and s == 1.0


def test_atan2_matches_numpy_in_every_quadrant_and_scale():
    rng = np.random.default_rng(2)
    n = 1_000_000
    y = rng.normal(size=n) * 10.0 ** rng.integers(-8, 8, n)
    x = rng.normal(size=n) * 10.0 ** rng.integers(-8, 8, n)
    out = np.empty(n)
    _atan2_many(y, x, out)
    ref = np.arctan2(y, x)
    ulps = _ulps(out, ref)
    assert np.max(ulps) <= 3.0  # worst near |y/x| = tan(π/8), where the octants meet
    assert np.mean(ulps > 1.0) < 1e-3
    assert np.max(np.abs(out - ref)) <= 4.5e-16  # 1 ulp of π absolute
    assert np.all(np.sign(out) == np.sign(ref))
    # all four quadrants are present
    assert {(a, b) for a, b in zip(np.sign(y[:100]), np.sign(x[:100]), strict=True)} >= {
        (1, 1), (1, -1), (-1, 1), (-1, -1)}


@pytest.mark.parametrize(
    ("y", "x"),
    [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (1.0, 0.0), (1.0, -0.0),
     (-1.0, 0.0), (-1.0, -0.0), (0.0, 1.0), (0.0, -1.0), (-0.0, -1.0), (-0.0, 1.0),
     (math.inf, math.inf), (-math.inf, math.inf), (math.inf, -math.inf),
     (-math.inf, -math.inf), (1.0, math.inf), (1.0, -math.inf), (-1.0, -math.inf),
     (math.inf, 1.0), (-math.inf, -1.0), (3.0, 3.0), (-2.0, 2.0), (5e-320, 1.0),
     (1.0, 5e-320), (1e300, 1e-300)],
)
def test_atan2_ieee_special_values(y, x):
    value, reference = fast_atan2(y, x), math.atan2(y, x)
    assert value == pytest.approx(reference, rel=3e-16, abs=0.0)
    assert math.copysign(1.0, value) == math.copysign(1.0, reference)  # signed zeros


def test_atan2_nan():
    assert math.isnan(fast_atan2(math.nan, 1.0))
    assert math.isnan(fast_atan2(1.0, math.nan))


def test_asin_matches_numpy_including_the_ends():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-1, 1, 1_000_000), [-1.0, 1.0, 0.0, -0.0,
                        1 - 2**-53, -1 + 2**-53, 1e-300]])
    out = np.empty_like(x)
    _asin_many(x, out)
    assert np.max(_ulps(out, np.arcsin(x))) <= 3.0
    assert out[-4] == 0.0 and math.copysign(1.0, out[-4]) == -1.0
    assert math.isnan(fast_asin(1.0 + 1e-15)) and math.isnan(fast_asin(math.nan))


def _run_without_jit(code):
    """stdout of ``python -c code`` with ``AHRSKIT_DISABLE_JIT=1``."""
    env = {**os.environ, "AHRSKIT_DISABLE_JIT": "1"}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True).stdout


def test_pure_python_fallback_agrees():
    """With AHRSKIT_DISABLE_JIT=1 the same functions run as Python, to the same values."""
    code = (
        "import math; from ahrskit._fastmath import fast_sincos, fast_atan2, fast_asin; "
        "v = [fast_sincos(x) for x in (0.3, -2.5, 7.0, -0.0)]; "
        "v += [fast_atan2(y, x) for y, x in ((1.0, -2.0), (-0.0, -1.0), (0.0, 0.0), (3.0, 4.0))]; "
        "v.append(fast_asin(0.9)); print(repr(v))"
    )
    values = eval(_run_without_jit(code))  # a list of floats and tuples printed by repr
    expected = [fast_sincos(x) for x in (0.3, -2.5, 7.0, -0.0)]
    expected += [fast_atan2(y, x) for y, x in ((1.0, -2.0), (-0.0, -1.0), (0.0, 0.0), (3.0, 4.0))]
    expected.append(fast_asin(0.9))
    assert values == expected
    assert values[0] == pytest.approx((math.sin(0.3), math.cos(0.3)), rel=3e-16)


@njit(error_model="numpy", cache=False)
def _fma(a, b, c):
    return fma(a, b, c)


def test_without_jit_special_values_and_fma_are_the_jits():
    """JIT off behaves like the JIT: NaN for ±inf/NaN in sincos, fma rounded once."""
    a, b, c = 1.0 + 2.0**-30, 1.0 - 2.0**-30, -1.0  # a·b + c = -2⁻⁶⁰ exactly; two roundings: 0
    code = (
        "import math; from ahrskit._fastmath import fast_sincos, fma; "
        f"print(repr([fast_sincos(math.inf), fast_sincos(-math.inf), fast_sincos(math.nan), "
        f"fast_sincos(2e6), fma({a!r}, {b!r}, {c!r}), fma(-0.0, 1.0, 0.0), fma(0.0, 1.0, -0.0)]))"
    )
    got = eval(_run_without_jit(code).replace("nan", "float('nan')"))
    expected = [fast_sincos(math.inf), fast_sincos(-math.inf), fast_sincos(math.nan),
                fast_sincos(2e6), _fma(a, b, c), _fma(-0.0, 1.0, 0.0), _fma(0.0, 1.0, -0.0)]
    for g, e in zip(got[:4], expected[:4], strict=True):
        assert all(math.isnan(x) for x in g + e)
    assert got[4] == expected[4] == -(2.0**-60)
    assert [math.copysign(1.0, x) for x in got[5:]] == [
        math.copysign(1.0, x) for x in expected[5:]]


# --- the streaming fast path built on these kernels (Estimator -> compiled entry point) -----


def _sample(k):
    g = np.array([0.1 * np.sin(k), 0.2, -0.1])
    a = np.array([0.3, -0.2, 9.7])
    m = np.array([5.0, 20.0, -40.0])
    return g, a, m


def test_fast_path_takes_any_layout_and_type_and_gives_the_same_result():
    import ahrskit

    ref = ahrskit.Estimator("paper-ekf", rate_hz=100.0)
    other = ahrskit.Estimator("paper-ekf", rate_hz=100.0)
    wide = np.zeros((3, 6))
    for k in range(20):
        g, a, m = _sample(k)
        q = ref.update(g, a, m)
        wide[0, ::2], wide[1, ::2], wide[2, ::2] = g, a, m  # strided (3,) views
        inputs = [(wide[0, ::2], wide[1, ::2], wide[2, ::2]),
                  (list(g), tuple(a), m.astype(np.float32).astype(np.float64)),
                  (g.astype(np.float32), a, m)][k % 3]
        q2 = other.update(*inputs, dt=0.01 if k % 2 else None)
        if k % 3 == 2:  # float32 rounding of gyr changes the result slightly
            assert np.allclose(q2, q, atol=1e-6)
            other.set_state(ref.get_state())
        else:
            assert np.array_equal(q2, q)
    assert q is not ref.update(g, a, m)  # a new array every call


def test_fast_path_rejects_bad_samples_without_touching_the_state():
    import ahrskit

    est = ahrskit.Estimator("paper-ekf", rate_hz=100.0)
    g, a, m = _sample(0)
    est.update(g, a, m)
    before = est.get_state()
    for bad in ({"gyr": np.array([np.nan, 0.0, 0.0])}, {"acc": np.array([0.0, np.inf, 1.0])},
                {"acc": np.zeros(4)}, {"gyr": np.zeros((1, 3))}, {"dt": -0.01},
                {"dt": np.inf}, {"acc": "abc"}):
        args = {"gyr": g, "acc": a, "mag": m, "dt": None, **bad}
        with pytest.raises(ValueError):
            est.update(args["gyr"], args["acc"], args["mag"], dt=args["dt"])
        assert np.array_equal(est.get_state(), before)
    ned = ahrskit.Estimator("paper-ekf", rate_hz=100.0, frame="NED")  # the general path
    with pytest.raises(ValueError, match="NaN"):
        ned.update(np.array([np.nan, 0.0, 0.0]), a, m)


def test_buffer_at_reads_and_writes_the_array_at_an_address():
    from ahrskit._jit import buffer_at, njit

    @njit(cache=False)
    def scale_in_place(address, n, factor):
        b = buffer_at(address, n)
        for i in range(n):
            b[i] *= factor
        return b[n - 1]

    buf = np.arange(5.0)
    assert scale_in_place(buf.ctypes.data, 5, 3.0) == 12.0
    np.testing.assert_array_equal(buf, [0.0, 3.0, 6.0, 9.0, 12.0])


def test_streams_by_address_run_the_same_without_jit():
    """The streaming entry points take their buffer by address; as plain Python too."""
    import ahrskit

    code = (
        "import numpy as np, ahrskit\n"
        "out = []\n"
        "for method in ('paper-ekf', 'mekf', 'paper-ekf-6d'):\n"
        "    est = ahrskit.Estimator(method, rate_hz=100.0)\n"
        "    for k in range(4):\n"
        "        g = np.array([0.1 * np.sin(k), 0.2, -0.1]); a = np.array([0.3, -0.2, 9.7])\n"
        "        q = est.update(g, a, np.array([5.0, 20.0, -40.0]))\n"
        "    out.append(q.tolist())\n"
        "print(repr(out))\n"
    )
    out = _run_without_jit(code)
    expected = []
    for method in ("paper-ekf", "mekf", "paper-ekf-6d"):
        est = ahrskit.Estimator(method, rate_hz=100.0)
        for k in range(4):
            g, a, m = _sample(k)
            q = est.update(g, a, m)
        expected.append(q.tolist())
    np.testing.assert_allclose(np.array(eval(out)), np.array(expected), rtol=0, atol=1e-12)


def test_pool_append_fills_rows_in_order_and_wraps():
    from ahrskit._jit import POOL_SIZE, buffer_at, njit, pool_append

    @njit(cache=False)
    def append(address, pool_address, x):
        return pool_append(buffer_at(address, 3), 2, pool_address, (x, 0.0, 0.0, 1.0))

    buf, pool = np.zeros(3), np.zeros((POOL_SIZE, 4))
    rows = [append(buf.ctypes.data, pool.ctypes.data, float(k)) for k in range(POOL_SIZE + 2)]
    assert rows == [*range(POOL_SIZE), 0, 1]
    assert pool[1, 0] == float(POOL_SIZE + 1) and pool[POOL_SIZE - 1, 0] == POOL_SIZE - 1.0
    assert append(buf.ctypes.data, 0, 5.0) == 0 and buf[2] == 2.0  # no pool: counter kept


def test_streamed_quaternions_are_distinct_arrays_across_pool_blocks():
    import ahrskit
    from ahrskit._jit import POOL_SIZE

    for method in ("paper-ekf", "mekf"):
        est = ahrskit.Estimator(method, rate_hz=100.0)
        ref = ahrskit.Estimator(method, rate_hz=100.0)
        kept = [est.update(*_sample(k)) for k in range(2 * POOL_SIZE + 3)]
        copies = [ref._stream.update(*_sample(k), 0.01) for k in range(2 * POOL_SIZE + 3)]
        np.testing.assert_array_equal(np.array(kept), np.array(copies))
        kept[0][:] = 0.0  # a user's edit touches no other result and not the filter
        np.testing.assert_array_equal(kept[1], copies[1])
        last = est.update(*_sample(0))
        np.testing.assert_array_equal(last, ref._stream.update(*_sample(0), 0.01))
