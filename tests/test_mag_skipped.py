"""Invalid magnetometer samples stay out of every method.

A zero, NaN, saturated or device-flagged sample moves no heading by 0.5°; zero rows at the
start of a recording give the heading of the same recording without them; a streamed sample
that cannot be a field is a sample without magnetometer.
"""

from __future__ import annotations

import numpy as np
import pytest

import ahrskit
from ahrskit.filters import get_method, method_names
from ahrskit.io import Recording
from ahrskit.peers import is_installed

from ._motion import noisy_tumbling

RATE_HZ = 100.0
_PEER_MODULES = {"vqf": "ahrskit.peers.vqf_peer", "imufusion": "ahrskit.peers.imufusion_peer",
                 "ahrs": "ahrskit.peers.ahrs_peer"}
#: The ``ahrs`` filters are pure Python (tens of µs a sample): a shorter recording for them.
_SLOW = ("ahrs-ekf", "ahrs-madgwick", "ahrs-mahony")


def _available(name: str) -> bool:
    module = next((m for k, m in _PEER_MODULES.items() if name.startswith(k)), None)
    return module is None or is_installed(module)


MAG_METHODS = [m for m in method_names() if _available(m) and get_method(m).uses_mag]
STREAMING_MAG = [m for m in MAG_METHODS if get_method(m).stream is not None]


def _motion(n: int):
    return noisy_tumbling(n, RATE_HZ)


def _length(method: str) -> int:
    return 300 if method in _SLOW else 2000


def _heading_change_deg(a: ahrskit.Estimate, b: ahrskit.Estimate) -> float:
    return float(np.max(np.abs((a.heading_deg - b.heading_deg + 180.0) % 360.0 - 180.0)))


@pytest.mark.parametrize("method", MAG_METHODS)
def test_a_zero_nan_or_overflowed_sample_moves_the_heading_less_than_half_a_degree(method):
    """The probe: one all-zero sample pulled paper-ekf's heading 96° (paper-ekf-bias 120°)."""
    gyr, acc, mag = _motion(_length(method))
    clean = ahrskit.estimate(gyr, acc, mag, rate_hz=RATE_HZ, method=method)
    assert clean.mag_skipped_count == 0
    k = gyr.shape[0] // 2
    bads = ([0.0, 0.0, 0.0], [np.nan] * 3, [4912.0, 0.0, 0.0], [3000.0, -1500.0, 500.0])
    for bad in bads[::3] if method in _SLOW else bads:
        m = mag.copy()
        m[k] = bad
        est = ahrskit.estimate(gyr, acc, m, rate_hz=RATE_HZ, method=method)
        assert est.mag_skipped_count == 1 and est.mag_skipped[k]
        assert _heading_change_deg(est, clean) < 0.5, bad


@pytest.mark.parametrize("method", MAG_METHODS)
def test_rows_the_device_flags_are_not_fused(method):
    """``Recording.mag_valid`` False (MAG_OVERFLOW): the same estimate as those rows zero."""
    gyr, acc, mag = _motion(_length(method))
    flagged = np.zeros(gyr.shape[0], bool)
    flagged[100:200] = True
    wild = mag.copy()
    wild[flagged] = [300.0, -200.0, 50.0]  # plausible-looking numbers, not the field
    rec = Recording(gyr=gyr, acc=acc, mag=wild, rate_hz=RATE_HZ, mag_valid=~flagged)
    zeroed = mag.copy()
    zeroed[flagged] = 0.0
    est = ahrskit.estimate(rec, method=method)
    assert est.mag_skipped_count == 100
    expected = ahrskit.estimate(gyr, acc, zeroed, rate_hz=RATE_HZ, method=method)
    np.testing.assert_array_equal(est.quat, expected.quat)


#: Zero magnetometer rows at the start: the heading after them against the same recording
#: without them. Both start their heading from the same magnetometer sample, but the run with
#: the leading rows has had 3 s more to settle its tilt and gyro bias, and a tilt error leaks
#: into the magnetic heading (×tan(dip) = 2 here): measured at most 0.37° (mekf) over the
#: 20 s after the rows, 0.36° vqf, 0.33° paper-ekf-bias, 0.25° paper-ekf, 0.06° mekf-smoother
#: and vqf-offline, 0 for imufusion and the ahrs filters (restarted at the first field).
LEADING_ZEROS_TOL_DEG = 0.5


@pytest.mark.parametrize("method", MAG_METHODS)
def test_zero_rows_at_the_start_give_the_heading_of_the_recording_without_them(method):
    lead = 100 if method in _SLOW else 300
    gyr, acc, mag = _motion(_length(method) + lead)
    m = mag.copy()
    m[:lead] = 0.0
    est = ahrskit.estimate(gyr, acc, m, rate_hz=RATE_HZ, method=method)
    assert est.mag_skipped_count == lead
    cut = ahrskit.estimate(gyr[lead:], acc[lead:], mag[lead:], rate_hz=RATE_HZ, method=method)
    after = ahrskit.Estimate(quat=est.quat[lead:], method=method, params=est.params)
    assert _heading_change_deg(after, cut) < LEADING_ZEROS_TOL_DEG


@pytest.mark.parametrize("method", STREAMING_MAG)
def test_a_streamed_sample_that_cannot_be_a_field_is_a_sample_without_magnetometer(method):
    gyr, acc, mag = _motion(40)
    for bad in (np.zeros(3), np.full(3, np.nan), np.array([0.0, np.inf, 1.0]),
                np.array([4912.0, 0.0, 0.0])):
        with_bad = ahrskit.Estimator(method, rate_hz=RATE_HZ)
        without = ahrskit.Estimator(method, rate_hz=RATE_HZ)
        for k in range(40):
            if k == 20:
                q_bad = with_bad.update(gyr[k], acc[k], bad)
                q_none = without.update(gyr[k], acc[k], None)
                np.testing.assert_array_equal(q_bad, q_none)
            else:
                q_bad = with_bad.update(gyr[k], acc[k], mag[k])
                q_none = without.update(gyr[k], acc[k], mag[k])
        np.testing.assert_array_equal(q_bad, q_none)


@pytest.mark.parametrize("method", ["mekf", "paper-ekf", "paper-ekf-bias"])
def test_update_block_and_blocks_skip_invalid_rows_as_estimate_does(method):
    from ahrskit.blocks import Block, BlockRunner

    gyr, acc, mag = _motion(600)
    m = mag.copy()
    m[:50] = 0.0
    m[300] = np.nan
    flag = np.ones(600, bool)
    flag[400:420] = False
    whole = ahrskit.estimate(gyr, acc, m, rate_hz=RATE_HZ, method=method, mag_valid=flag)
    assert whole.mag_skipped_count == 71
    runner = BlockRunner(method, rate_hz=RATE_HZ)
    parts = [runner.run(Block(gyr[s:s + 200], acc[s:s + 200], m[s:s + 200], None,
                              flag[s:s + 200])) for s in (0, 200, 400)]
    np.testing.assert_allclose(np.concatenate([p.quat for p in parts]), whole.quat, atol=1e-12)
    assert sum(p.mag_skipped_count for p in parts) == 71
    stream = ahrskit.Estimator(method, rate_hz=RATE_HZ)
    no_flag = m.copy()
    no_flag[~flag] = np.nan
    q = np.concatenate([stream.update_block(gyr[s:s + 200], acc[s:s + 200], no_flag[s:s + 200])
                        for s in (0, 200, 400)])
    np.testing.assert_allclose(q, whole.quat, atol=1e-12)


def test_a_recording_without_any_usable_field_is_estimated_as_without_magnetometer():
    gyr, acc, mag = _motion(300)
    for method in ("mekf", "paper-ekf", "paper-ekf-bias"):
        est = ahrskit.estimate(gyr, acc, np.zeros_like(mag), rate_hz=RATE_HZ, method=method)
        assert est.mag_skipped_count == 300
        without = ahrskit.estimate(gyr, acc, rate_hz=RATE_HZ, method=method)
        np.testing.assert_array_equal(est.quat, without.quat)


def test_mag_valid_of_a_wrong_shape_is_refused():
    gyr, acc, mag = _motion(50)
    with pytest.raises(ValueError, match="mag_valid must have shape"):
        ahrskit.estimate(gyr, acc, mag, rate_hz=RATE_HZ, mag_valid=np.ones(49, bool))
