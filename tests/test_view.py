"""ahrskit.view without a browser: conventions, the lock-free feed, the server, replays, CLI."""

from __future__ import annotations

import json
import urllib.error
import urllib.request

import numpy as np
import pytest

from ahrskit import Estimator, estimate, quaternion
from ahrskit.cli.main import build_parser, main
from ahrskit.io import load, save_estimate
from ahrskit.view import LiveFeed, ViewServer, load_replay, replay_payload, stream_flags
from ahrskit.view.feed import FeedCursor
from ahrskit.view.frames import Q_ENU_TO_THREE, compass_heading_deg, display_angles_deg
from ahrskit.view.replay import Replay, as_replay
from ahrskit.view.server import is_loopback

EXCERPT = "tests/data/broad_excerpt.hdf5"


# -- conventions -----------------------------------------------------------------------------
def test_enu_maps_to_three_js_y_up_world():
    r = lambda v: quaternion.rotate(Q_ENU_TO_THREE, v)  # noqa: E731
    np.testing.assert_allclose(r([1, 0, 0]), [1, 0, 0], atol=1e-15)   # east: right (+x)
    np.testing.assert_allclose(r([0, 0, 1]), [0, 1, 0], atol=1e-15)   # up: +y
    np.testing.assert_allclose(r([0, 1, 0]), [0, 0, -1], atol=1e-15)  # north: into the screen


@pytest.mark.parametrize(("yaw_deg", "heading_deg"), [(90, 0), (0, 90), (-90, 180), (180, 270)])
def test_compass_heading_is_clockwise_from_north(yaw_deg, heading_deg):
    assert compass_heading_deg(np.radians(yaw_deg)) == pytest.approx(heading_deg)


def test_display_angles_of_a_known_pose():
    q = quaternion.from_euler(np.radians(10.0), np.radians(-20.0), np.radians(30.0))
    np.testing.assert_allclose(display_angles_deg(q), [10.0, -20.0, 30.0, 60.0], atol=1e-9)


# -- feed ------------------------------------------------------------------------------------
def _pose(k: int) -> np.ndarray:
    return quaternion.from_euler(0.0, 0.0, 0.001 * k)


def test_feed_cursor_sends_latest_state_and_decimates_plot_rows():
    feed, cursor = LiveFeed(), None
    cursor = FeedCursor(feed, plot_hz=100.0)
    assert cursor.next_message() is None
    feed.push([(k / 1000.0, _pose(k)) for k in range(1000)], arrival_s=12.5)  # 1 s at 1 kHz
    msg = cursor.next_message()
    assert msg["state"]["i"] == 999 and msg["state"]["q"] == _pose(999).tolist()
    assert msg["state"]["arrival_ms"] == 12500.0
    assert len(msg["plot"]) == 100  # 100 Hz of rows out of 1 kHz of samples
    t, *q = msg["plot"][7]  # rows [t, w, x, y, z]: every 10th sample, rounded for the plot
    assert t == 0.07 and q == pytest.approx(_pose(70), abs=5e-7)
    assert cursor.next_message() is None


def test_feed_cursor_sends_flags_and_counters_only_when_they_change():
    feed = LiveFeed()
    cursor = FeedCursor(feed)
    feed.flags, feed.counters = {"rest": True}, {"received": 1}
    feed.push([(0.0, _pose(0))])
    first = cursor.next_message()
    assert first["flags"] == {"rest": True} and first["counters"] == {"received": 1}
    feed.flags, feed.counters = {"rest": True}, {"received": 2}  # new dicts, same flags
    feed.push([(0.01, _pose(1))])
    second = cursor.next_message()
    assert "flags" not in second and second["counters"] == {"received": 2}
    feed.flags = {"rest": False}
    feed.push([(0.02, _pose(2))])
    assert cursor.next_message()["flags"] == {"rest": False}


def test_feed_ring_overrun_is_counted_not_hidden():
    feed = LiveFeed(capacity=64)
    cursor = FeedCursor(feed)
    feed.push([(k * 0.01, _pose(k)) for k in range(200)])
    msg = cursor.next_message()
    assert msg["state"]["i"] == 199
    assert msg["skipped"] == 200 - 63


def test_a_late_page_starts_at_the_newest_sample_without_counting_the_past_as_skipped():
    feed = LiveFeed()
    feed.push([(k * 0.01, _pose(k)) for k in range(500)])
    msg = FeedCursor(feed).next_message()
    assert msg["state"]["i"] == 499 and msg["skipped"] == 0


def test_feed_skips_a_slot_the_writer_refilled_during_a_read():
    feed = LiveFeed(capacity=8)
    feed.push([(k * 0.01, _pose(k)) for k in range(5)])
    feed._ring[2] = (10, 0.1, _pose(10), 0.0)  # as if overwritten after `count` was read
    got, lost = feed.since(0)
    assert [s[0] for s in got] == [0, 1, 3, 4] and lost == 0


def test_stream_flags_of_mekf_and_paper_ekf():
    acc, gyr, mag = np.array([0, 0, 9.81]), np.zeros(3), np.array([0.0, 20.0, -40.0])
    mekf = Estimator("mekf", rate_hz=100.0)
    mekf.update(gyr, acc, mag)
    flags = stream_flags(mekf, mag_given=True)
    assert set(flags) >= {"rest", "mag_disturbed", "acc_rejected", "mag_used", "gyr_bias_deg_s"}
    assert flags["mag_used"] is (not flags["mag_disturbed"])
    for _ in range(300):  # at rest with a gyro offset: the flags are the estimator's
        mekf.update(np.array([0.001, -0.002, 0.0]), acc, mag)
    diag, flags = mekf.diagnostics, stream_flags(mekf, mag_given=True)
    assert flags["rest"] is bool(diag["rest"]) is True
    assert flags["gyr_bias_deg_s"] == pytest.approx(np.degrees(diag["gyr_bias"]), abs=1e-4)
    paper = Estimator("paper-ekf", rate_hz=100.0)
    paper.update(gyr, acc)
    assert stream_flags(paper, mag_given=False) == {"mag_used": False}


def test_calibration_tap_passes_blocks_through_and_collects_points():
    from types import SimpleNamespace

    from ahrskit.view.publish import CalibrationTap

    stats = SimpleNamespace(received=7, dropped=1, crc_errors=2, resyncs=0)
    blocks = [SimpleNamespace(mag=np.full((3, 3), float(k))) for k in range(2)]
    session = SimpleNamespace(reader=SimpleNamespace(stats=stats, rate_hz=100.0),
                              blocks=lambda **kw: iter(blocks), name="sess")
    feed = LiveFeed()
    tap = CalibrationTap(session, feed)
    assert list(tap.blocks(stop=None)) == blocks and tap.name == "sess"
    assert len(feed.points) == 6
    assert feed.counters == {"received": 7, "dropped": 1, "crc_errors": 2, "resyncs": 0,
                             "rate_hz": 100.0}


# -- server ----------------------------------------------------------------------------------
def _get(url: str) -> tuple[str, bytes]:
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.headers["Content-Type"], r.read()


def test_server_serves_page_assets_and_no_other_file():
    with ViewServer("live", port=0) as server:
        kind, body = _get(server.url)
        assert kind == "text/html" and b"ahrskit view" in body
        kind, body = _get(server.url + "static/three.view.min.js")
        assert kind == "text/javascript" and len(body) > 100_000
        assert json.loads(_get(server.url + "config.json")[1])["exposed"] is False
        for bad in ("static/../server.py", "static/nothing.js", "replay.json"):
            with pytest.raises(urllib.error.HTTPError):
                _get(server.url + bad)


def test_page_loads_nothing_from_the_network():
    with ViewServer("live", port=0) as server:
        for name, data in server.files.items():
            if name.endswith((".html", ".js", ".css")) and name != "three.view.min.js":
                text = data.decode()
                assert "https://" not in text and "http://" not in text, name


def test_events_stream_carries_exact_quaternions_then_the_end():
    with ViewServer("live", port=0) as server:
        q = quaternion.from_euler(0.1, -0.2, 0.3)
        server.feed.push([(0.0, q)])
        server.feed.ended = True
        with urllib.request.urlopen(server.url + "events", timeout=10) as r:
            lines = [ln for ln in r.read().decode().splitlines() if ln.startswith("data: ")]
    first, last = json.loads(lines[0][6:]), json.loads(lines[-1][6:])
    assert first["state"]["q"] == q.tolist()  # bit-exact through JSON
    assert last == {"ended": True}


def test_binding_beyond_loopback_is_stated():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0")
    with ViewServer("live", host="0.0.0.0", port=0) as server:
        assert server.config["exposed"] is True
        assert "reachable from other machines" in server.notice()
        assert server.url.startswith("http://127.0.0.1:")


def test_busy_port_is_a_clear_error():
    with ViewServer("live", port=0) as server, pytest.raises(ValueError, match="--view-port"):
        ViewServer("live", port=server.port)


# -- replay ----------------------------------------------------------------------------------
def test_replay_of_a_recording_has_reference_and_errors():
    rep = load_replay(EXCERPT, "mekf")
    rec = load(EXCERPT)
    np.testing.assert_array_equal(rep.quat_ref, rec.quat_ref)
    p = replay_payload(rep, max_samples=500)
    n = len(p["index"])
    assert p["stride"] == 4 and n == 500 and len(p["q"]) == 4 * n and len(p["error_deg"]) == 3 * n
    assert {"rest", "mag_disturbed"} <= set(p["flags"])
    json.dumps(p, allow_nan=False)  # NaN became null


@pytest.mark.parametrize("suffix", [".csv", ".h5"])
def test_replay_of_an_estimate_file_with_a_reference_recording(tmp_path, suffix):
    rec = load(EXCERPT)
    est = estimate(rec.gyr, rec.acc, rec.mag, rate_hz=rec.rate_hz, method="paper-ekf")
    path = tmp_path / f"est{suffix}"
    save_estimate(path, est, rec.time_s)
    rep = load_replay(path, reference=EXCERPT)
    assert rep.method == "paper-ekf" and rep.quat_ref is not None
    np.testing.assert_allclose(rep.quat, est.quat, atol=1e-12)


def test_as_replay_takes_a_dict_or_an_object_and_converts_ned():
    q = quaternion.from_euler(np.zeros(3), np.zeros(3), np.radians([0.0, 45.0, 90.0]))
    obj = Replay(np.arange(3.0), quaternion.to_frame(q, "NED"), "m", "n", {})
    obj.frame = "NED"  # as an Estimate in NED
    as_dict = {"quat": obj.quat, "t_s": obj.t_s, "method": "m", "frame": "NED"}
    for source in (obj, as_dict):
        rep = as_replay(source)
        np.testing.assert_allclose(np.abs(np.sum(rep.quat * q, axis=1)), 1.0, atol=1e-12)
    with pytest.raises(ValueError, match="reference has 2 samples"):
        as_replay(as_dict, quat_ref=q[:2])


# -- command line ----------------------------------------------------------------------------
@pytest.mark.parametrize("cmd", [["live", "--simulate"], ["calibrate", "--simulate"]])
def test_view_options_of_live_and_calibrate(cmd):
    args = build_parser().parse_args([*cmd, "--view", "--host", "0.0.0.0", "--view-port", "9000"])
    assert args.view and args.host == "0.0.0.0" and args.view_port == 9000
    plain = build_parser().parse_args(cmd)
    assert not plain.view and plain.host == "127.0.0.1" and plain.view_port == 8765


def test_view_command_serves_a_recording_and_prints_where(capsys):
    assert main(["view", EXCERPT, "--view-port", "0", "--seconds", "0.3"]) == 0
    assert "view: open http://127.0.0.1:" in capsys.readouterr().err


def test_view_command_rejects_a_missing_file(capsys):
    assert main(["view", "no/such/file.hdf5", "--view-port", "0"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_replay_reads_a_logger_csv_with_a_column_map(tmp_path):
    """`ahrskit view FILE --map ...`: the recording is read with the user's column names."""
    rec = load(EXCERPT)
    n = 300
    rows = np.c_[np.arange(n) / rec.rate_hz, rec.gyr[:n], rec.acc[:n] / 9.80665]
    path = tmp_path / "logger.csv"
    path.write_text("time;gx;gy;gz;ax;ay;az\n"
                    + "\n".join(";".join(repr(float(v)) for v in r) for r in rows) + "\n")
    names = {"t_s": "time", **{f"gyr_{a}_rad_s": f"g{a}" for a in "xyz"},
             **{f"acc_{a}_g": f"a{a}" for a in "xyz"}}
    rep = load_replay(path, "mekf-6d", load_options={"columns": names})
    ref = estimate(rec.gyr[:n], rec.acc[:n], t_s=np.arange(n) / rec.rate_hz, method="mekf-6d")
    np.testing.assert_allclose(rep.quat, ref.quat, rtol=0, atol=1e-12)
