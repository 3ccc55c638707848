import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ahrskit import quaternion as Q
from ahrskit.conventions import EarthFrame

angles = st.floats(-3.1, 3.1)


@given(angles, st.floats(-1.5, 1.5), angles)
@settings(max_examples=60, deadline=None)
def test_euler_round_trip_matches_scipy(roll, pitch, yaw):
    q = Q.from_euler(roll, pitch, yaw)
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    assert np.allclose(Q.to_scipy(q).as_matrix(), ref.as_matrix(), atol=1e-12)
    assert np.allclose(Q.to_euler(q), [roll, pitch, yaw], atol=1e-9)


def test_multiply_and_rotate_match_scipy(rng):
    a = Rotation.random(20, random_state=1)
    b = Rotation.random(20, random_state=2)
    qa, qb = Q.from_scipy(a), Q.from_scipy(b)
    prod = Q.multiply(qa, qb)
    assert np.allclose(Q.to_scipy(prod).as_matrix(), (a * b).as_matrix(), atol=1e-12)
    v = rng.normal(size=(20, 3))
    assert np.allclose(Q.rotate(qa, v), a.apply(v), atol=1e-12)


def test_hand_values():
    # 90° yaw: sensor x (east at identity) points north = ENU +y
    q = Q.from_euler(0.0, 0.0, np.pi / 2)
    assert np.allclose(Q.rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)
    assert np.allclose(q, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])


def test_ned_output_rotates_enu_vectors_into_ned():
    rot = Rotation.random(10, random_state=3)
    q_enu = Q.from_scipy(rot)
    q_ned = Q.to_frame(q_enu, "NED")
    v = np.array([0.3, -1.2, 2.0])  # in the sensor (body x-forward, y-left, z-up) frame
    enu = Q.rotate(q_enu, v)
    ned = Q.rotate(q_ned, v * [1.0, -1.0, -1.0])  # the same vector in body x-fwd, y-right, z-down
    assert np.allclose(ned, np.stack([enu[:, 1], enu[:, 0], -enu[:, 2]], 1), atol=1e-12)
    assert Q.to_frame(q_enu, EarthFrame.ENU) is not q_enu


def test_scalar_kernels_match_vectorised(rng):
    p, q = Q.from_scipy(Rotation.random(2, random_state=4))
    out = np.empty(4)
    Q.qmul_into(p, q, out)
    assert np.allclose(out, Q.multiply(p, q))
    v = rng.normal(size=3)
    Q.qrotate_into(p, v, out[:3])
    assert np.allclose(out[:3], Q.rotate(p, v))
    Q.qrotate_inverse_into(p, v, out[:3])
    assert np.allclose(out[:3], Q.rotate(Q.conjugate(p), v))
    Q.qfrom_euler_into(0.3, -0.4, 2.0, out)
    assert np.allclose(out, Q.from_euler(0.3, -0.4, 2.0))
    Q.qfrom_rotvec_into(0.1, -0.2, 0.3, out)
    assert np.allclose(out, Q.from_scipy(Rotation.from_rotvec([0.1, -0.2, 0.3])))


def test_bad_shapes_and_frames():
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        Q.to_euler(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="zero quaternion"):
        Q.normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="unknown earth frame"):
        Q.to_frame([1.0, 0, 0, 0], "NWU")
