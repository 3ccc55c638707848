"""Conventions applied at the boundary, alike for every method (peers included).

A flat, face-up board at rest, its x axis to magnetic north (then east), in a field of 50 µT
dipping 60° below the horizon: heading 0° (90°), roll and pitch 0 in ENU and in NED.
"""

import math

import numpy as np
import pytest

import ahrskit
from ahrskit.conventions import Conventions, sensor_axes_matrix
from ahrskit.filters import get_method, method_names

G = 9.80665
FIELD_UT, DIP = 50.0, math.radians(60.0)
N = 3000  # 30 s at 100 Hz: every method settles from its initial guess


def board(x_towards: str, n: int = N):
    """Constant samples of a flat, face-up board whose x axis points north or east."""
    horizontal, down = FIELD_UT * math.cos(DIP), FIELD_UT * math.sin(DIP)
    # sensor x, y (left of x), z up: north lies along x (x north) or along y (x east)
    mag = [horizontal, 0.0, -down] if x_towards == "north" else [0.0, horizontal, -down]
    return np.zeros((n, 3)), np.tile([0.0, 0.0, G], (n, 1)), np.tile(mag, (n, 1))


def _installed(name):
    try:
        return get_method(name)
    except (ImportError, ValueError) as exc:  # a peer without its optional package
        pytest.skip(f"{name}: {exc}")


@pytest.mark.parametrize("method", method_names())
@pytest.mark.parametrize(("x_towards", "heading"), [("north", 0.0), ("east", 90.0)])
def test_flat_board_heading_and_roll_in_enu_and_ned(method, x_towards, heading):
    spec = _installed(method)
    gyr, acc, mag = board(x_towards)
    for frame in ("ENU", "NED"):
        est = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method=method, frame=frame)
        roll, pitch, _ = est.euler_deg[-1]
        assert abs(roll) < 1.0 and abs(pitch) < 1.0, (frame, roll, pitch)
        if spec.uses_mag:
            error = (est.heading_deg[-1] - heading + 180.0) % 360.0 - 180.0
            assert abs(error) < 1.0, (frame, est.heading_deg[-1])
    if spec.uses_mag:  # NED yaw is the compass heading; ENU yaw is 90° minus it
        ned_yaw = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method=method,
                                   frame="NED").euler_deg[-1, 2]
        assert abs((ned_yaw - heading + 180.0) % 360.0 - 180.0) < 1.0


@pytest.mark.parametrize("method", ["mekf", "paper-ekf", "vqf"])
def test_declination_turns_every_method_to_true_north(method):
    _installed(method)
    gyr, acc, mag = board("north", 1000)
    magnetic = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method=method)
    true = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method=method,
                            declination_rad=math.radians(-12.0))
    assert np.allclose((true.heading_deg - magnetic.heading_deg + 180) % 360 - 180, -12.0,
                       atol=1e-6)
    assert np.allclose(true.euler[:, :2], magnetic.euler[:, :2], atol=1e-9)
    assert true.declination_rad == pytest.approx(math.radians(-12.0))


def test_streaming_applies_the_same_conventions():
    gyr, acc, mag = board("east", 200)
    options = {"frame": "NED", "declination_rad": 0.1, "sensor_axes": "y,-x,z"}
    batch = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, **options)
    stream = ahrskit.Estimator(rate_hz=100.0, **options)
    quats = np.array([stream.update(gyr[k], acc[k], mag[k]) for k in range(200)])
    assert np.allclose(quats, batch.quat, atol=1e-9)


def test_sensor_axes_undo_an_upside_down_mounting():
    gyr, acc, mag = board("north", 1000)
    flipped = [s * [1.0, -1.0, -1.0] for s in (gyr, acc, mag)]  # board turned over about x
    upright = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0)
    undone = ahrskit.estimate(*flipped, rate_hz=100.0, sensor_axes="x,-y,-z")
    assert np.allclose(undone.quat, upright.quat, atol=1e-12)
    assert abs(ahrskit.estimate(*flipped, rate_hz=100.0).euler_deg[-1, 0]) > 179.0


def test_sensor_axes_text_and_matrix():
    assert np.array_equal(sensor_axes_matrix("y, -x, z"), [[0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    assert np.array_equal(sensor_axes_matrix(np.eye(3)), np.eye(3))
    for bad, message in [("x,y", "three signed axes"), ("x,x,z", "not a rotation"),
                         ("x,y,-z", "mirror"), (np.ones((2, 2)), "3×3")]:
        with pytest.raises(ValueError, match=message):
            sensor_axes_matrix(bad)
    with pytest.raises(ValueError, match="degrees"):
        Conventions.make(declination_rad=12.0)


def test_estimate_takes_a_recording_and_gives_tables():
    from ahrskit.io import Recording

    gyr, acc, mag = board("north", 100)
    rec = Recording(gyr=gyr, acc=acc, mag=mag, rate_hz=50.0)
    est = ahrskit.estimate(rec)
    assert est.method == "mekf"
    assert np.allclose(est.t_s, np.arange(100) / 50.0)
    assert np.allclose(est.quat, ahrskit.estimate(gyr, acc, mag, rate_hz=50.0).quat)
    assert est.rotation.as_quat().shape == (100, 4)
    assert np.allclose(est.rotation.as_quat()[:, [3, 0, 1, 2]], est.quat)
    frame = est.to_dataframe()
    assert list(frame.columns[:9]) == ["t_s", "q_w", "q_x", "q_y", "q_z", "roll_deg",
                                       "pitch_deg", "yaw_deg", "heading_deg"]
    assert "gyr_bias_x" in frame.columns and len(frame) == 100
    with pytest.raises(ValueError, match="takes no acc"):
        ahrskit.estimate(rec, acc)
