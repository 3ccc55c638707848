"""ahrskit.calibration.allan: against allantools, the white-noise law, intervals, bad input."""

import numpy as np
import pytest

from ahrskit.calibration import allan
from ahrskit.calibration.allan import edf, octave_factors

allantools = pytest.importorskip("allantools")


def _signal(n=20000, seed=3):
    rng = np.random.default_rng(seed)
    white = 0.01 * rng.standard_normal(n)
    walk = 1e-4 * np.cumsum(rng.standard_normal(n))
    return white + walk + 0.3  # an offset, as a gyro bias


def test_matches_allantools_oadev_to_1e9():
    y = _signal()
    res = allan(y, 100.0)
    taus, adev, _, _ = allantools.oadev(y, rate=100.0, data_type="freq", taus=res.taus_s)
    np.testing.assert_allclose(taus, res.taus_s)
    np.testing.assert_allclose(res.adev, adev, rtol=1e-9, atol=0)


def test_matches_allantools_on_chosen_taus_and_each_column():
    y = np.column_stack([_signal(seed=1), _signal(seed=2)])
    res = allan(y, 50.0, taus=[0.02, 0.1, 0.1, 1.0, 7.3, 1e6])
    np.testing.assert_array_equal(res.factors, [1, 5, 50, 365])  # duplicates, > N/2 dropped
    for c in range(2):
        _, adev, _, _ = allantools.oadev(y[:, c], rate=50.0, data_type="freq", taus=res.taus_s)
        np.testing.assert_allclose(res.adev[:, c], adev, rtol=1e-9, atol=0)


def test_white_noise_follows_n_over_sqrt_tau():
    rate, density = 100.0, 2e-3  # rad/s/√Hz
    rng = np.random.default_rng(0)
    y = density * np.sqrt(rate) * rng.standard_normal((200_000, 3))
    res = allan(y, rate, taus=[0.01, 0.1, 1.0])
    expected = density / np.sqrt(res.taus_s)
    np.testing.assert_allclose(res.adev.mean(axis=1), expected, rtol=0.02)
    assert np.all(res.lo < res.adev) and np.all(res.adev < res.hi)


def test_intervals_cover_white_noise_at_their_level():
    rate, n, trials = 10.0, 4000, 300
    rng = np.random.default_rng(5)
    inside = 0
    for _ in range(trials):
        res = allan(rng.standard_normal(n), rate, taus=[1.6], slope=-0.5, confidence=0.9)
        truth = 1.0 / np.sqrt(1.6 * rate)  # σ² = σ_y² / m
        inside += int(res.lo[0] <= truth <= res.hi[0])
    assert 0.85 <= inside / trials <= 0.95


def test_edf_of_white_noise_at_one_sample_is_about_three_halves_n():
    nu = edf(100_001, [1], [-0.5])
    assert nu[0] == pytest.approx((1.5 * 100_000 - 2.0) * 4 / 9, rel=1e-4)
    assert edf(1001, [2, 2, 2], [-0.5, 0.0, 0.5]).shape == (3,)


def test_octave_factors_stop_at_half_the_samples():
    np.testing.assert_array_equal(octave_factors(9), [1, 2, 4])
    with pytest.raises(ValueError, match="at least 2 samples"):
        octave_factors(1)


@pytest.mark.parametrize(
    ("signal", "kwargs", "match"),
    [
        (np.ones(1), {}, "N ≥ 2"),
        (np.array([1.0, np.nan, 2.0]), {}, "non-finite"),
        (np.ones(100), {"taus": [-1.0]}, "positive finite"),
        (np.ones(100), {"taus": [100.0]}, "no τ"),
        (np.ones(100), {"confidence": 1.5}, "confidence"),
    ],
)
def test_bad_input_is_a_clear_value_error(signal, kwargs, match):
    with pytest.raises(ValueError, match=match):
        allan(signal, 10.0, **kwargs)


def _sums_in_order(x, factors):
    """The Allan sums of allan.py's docstring, each added term by term in order of i."""
    out = np.zeros((len(factors), x.shape[0]))
    for c, row in enumerate(x.tolist()):
        for j, m in enumerate(int(f) for f in factors):
            acc = 0.0
            for i in range(len(row) - 2 * m):
                d = row[i + 2 * m] - 2.0 * row[i + m] + row[i]
                acc += d * d
            out[j, c] = acc / (len(row) - 2 * m)
    return out


@pytest.mark.parametrize("block", [1, 7, 64, 2048])
def test_single_pass_sums_are_the_term_by_term_sums_bit_for_bit(block):
    from ahrskit.calibration.allan import _avar_sums, _integrate

    x = _integrate(np.column_stack([_signal(n=1500, seed=4), _signal(n=1500, seed=5)]), 100.0)
    for factors in (octave_factors(1500), np.array([1, 3, 5, 7, 50, 365, 700, 749])):
        expected = _sums_in_order(x, factors)
        np.testing.assert_array_equal(_avar_sums(x, factors, block), expected)


@pytest.mark.parametrize("threads", [2, 3])
def test_threads_give_the_same_bits_and_leave_no_thread_behind(threads):
    import threading

    from ahrskit.parallel.pool import start_method

    before = (threading.active_count(), start_method())
    for y, taus in ((_signal(), None), (np.column_stack([_signal(seed=s) for s in (6, 7, 8)]),
                                        [0.01, 0.05, 0.3, 2.0, 9.0])):  # fmt: skip
        one, many = allan(y, 100.0, taus), allan(y, 100.0, taus, threads=threads)
        for field in ("adev", "lo", "hi", "edf"):
            np.testing.assert_array_equal(getattr(many, field), getattr(one, field))
    assert (threading.active_count(), start_method()) == before  # a fork pool still forks


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_threads_must_be_a_positive_integer(threads):
    with pytest.raises(ValueError, match="threads must be a positive integer"):
        allan(_signal(n=100), 100.0, threads=threads)
