"""The view in a real browser (headless Chromium): live stream, replay, calibration sphere.

Skipped, naming what is missing, without selenium, chromium or chromium-driver. Screenshots
go to the test's tmp folder.
"""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from ahrskit import Estimator
from ahrskit.view import LiveFeed, ViewServer, load_replay, replay_payload
from ahrskit.view.publish import publish_block
from tests._browser import open_browser, wait_for

SNAPSHOT = "return window.ahrskitView.snapshot()"
READY = "return Boolean(window.ahrskitView && window.ahrskitView.ready)"
ANGLES_TEXT = ("return ['roll', 'pitch', 'yaw', 'heading'].map("
               "(k) => document.getElementById(k).textContent)")


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    """One browser for the module (starting one takes seconds); each test loads its page."""
    driver = open_browser(tmp_path_factory.mktemp("chromium-profile"))
    yield driver
    driver.quit()


def _open(browser, url: str) -> None:
    browser.get(url)
    wait_for(lambda: browser.execute_script(READY), what="window.ahrskitView.ready")


def _stream_rot_z(feed: LiveFeed, quats: list, seconds: float = 3.0) -> None:
    """One turn about z through the simulated board; every quaternion kept in ``quats``."""
    from ahrskit.devices.session import open_simulated_session, simulated_config
    from ahrskit.devices.simulator import simulated_counts

    rng = np.random.default_rng(7)
    cfg = simulated_config("MPU9250", rng)
    counts = simulated_counts(cfg, seconds, 100, rng, "rot_z")
    est = Estimator("mekf", rate_hz=100.0)
    with open_simulated_session(cfg, counts) as session:
        for block in session.blocks():
            items = []
            for k in range(len(block)):
                q = est.update(block.gyr[k], block.acc[k], block.mag[k], dt=0.01)
                quats.append(q)
                items.append((float(block.t_s[k]), q))
            publish_block(feed, est, items, block, session, 100.0)


def test_live_board_follows_the_estimator_sample_for_sample(browser, tmp_path):
    with ViewServer("live", port=0, title="test") as server:
        _open(browser, server.url)
        quats: list = []
        _stream_rot_z(server.feed, quats)  # the page reads while the board turns
        last = len(quats) - 1
        wait_for(lambda: browser.execute_script(SNAPSHOT)["i"] == last, what="the last sample")
        seen = dict(browser.execute_script("return window.ahrskitView.history()"))
        latencies = [v for _, v in browser.execute_script("return window.ahrskitView.latencies()")]
        browser.save_screenshot(str(tmp_path / "live.png"))
    seen = {int(i): np.asarray(q) for i, q in seen.items()}
    # a busy machine renders few frames: ask for a handful, spread over the turn
    assert last in seen and len(seen) >= 5, f"the page showed only {len(seen)} samples"
    for i, q in seen.items():
        np.testing.assert_allclose(q, quats[i], atol=1e-6, err_msg=f"sample {i}")
    first = seen[min(seen)]
    turned = max(np.degrees(2 * np.arccos(min(1.0, abs(float(q @ first))))) for q in seen.values())
    assert turned > 90.0, f"the board turned only {turned:.0f}° on the page"
    # arrival (host clock) precedes the frame (the page's clock): the timestamps agree
    assert latencies and min(latencies) > -20.0


def _shown_flags(browser) -> dict:
    """The page's flag chips (on or off) and its gyro-bias line."""
    return browser.execute_script(
        "const f = {}; for (const el of document.querySelectorAll('#flags .flag')) "
        "f[el.dataset.flag] = el.classList.contains('on'); "
        "const note = document.querySelector('#flags .note'); "
        "f.gyr_bias = note ? note.textContent : null; return f;")


def test_page_shows_the_estimators_flags_and_angles(browser):
    """The chips follow Estimator.diagnostics (rest, then a disturbed magnetometer), and the
    numbers are display_angles_deg of the shown quaternion."""
    from types import SimpleNamespace

    from ahrskit.view.frames import display_angles_deg

    stats = SimpleNamespace(received=0, dropped=0, crc_errors=0, resyncs=0)
    session = SimpleNamespace(reader=SimpleNamespace(stats=stats))
    est = Estimator("mekf", rate_hz=100.0)
    gyr, acc, mag = np.array([0.001, -0.002, 0.0005]), np.array([0.0, 0.0, 9.81]), np.array(
        [0.0, 20.0, -40.0])
    with ViewServer("live", port=0) as server:
        _open(browser, server.url)
        k = 0
        for field, n in ((mag, 300), (2.0 * mag, 5)):  # at rest; then twice the field
            items = []
            for _ in range(n):
                items.append((0.01 * k, est.update(gyr, acc, field, dt=0.01)))
                k += 1
            stats.received = k
            server.feed.flags_time = -np.inf  # refresh the flags with this block
            publish_block(server.feed, est, items, SimpleNamespace(mag=field[None]), session)
            wait_for(lambda k=k: browser.execute_script(SNAPSHOT)["i"] == k - 1, what="the block")
            diag = est.diagnostics
            bias = ", ".join(f"{v:.3f}" for v in np.degrees(diag["gyr_bias"]))
            want = {"rest": bool(diag["rest"]), "mag_disturbed": bool(diag["mag_disturbed"]),
                    "acc_rejected": bool(diag["acc_rejected"]),
                    "mag_used": not bool(diag["mag_disturbed"]),
                    "gyr_bias": f"gyro bias (°/s): {bias}"}
            wait_for(lambda want=want: _shown_flags(browser) == want, timeout_s=5,
                     what=f"the flags {want} (shown: {_shown_flags(browser)})")
            q = np.asarray(browser.execute_script(SNAPSHOT)["q"])
            np.testing.assert_allclose(q, items[-1][1], atol=1e-12)
            shown = browser.execute_script("return window.ahrskitView.shownAnglesDeg()")
            np.testing.assert_allclose(shown, display_angles_deg(q), atol=1e-9)
            numbers = [f"{v:.2f}" for v in display_angles_deg(q)]
            wait_for(lambda numbers=numbers: browser.execute_script(ANGLES_TEXT) == numbers,
                     timeout_s=5, what=f"the numbers {numbers}")
    assert want["rest"] and want["mag_disturbed"]  # both phases showed something


def test_page_maps_enu_to_the_three_js_world(browser):
    from ahrskit import quaternion
    from ahrskit.view.frames import enu_to_three
    from ahrskit.view.replay import Replay

    poses_deg = np.array([[0, 0, 90], [90, 0, 0], [0, 0, 0], [20, -35, 130], [-60, 80, -10]])
    q = quaternion.from_euler(*np.radians(poses_deg).T)
    rep = Replay(np.arange(len(q), dtype=float), q, "poses", "known poses", {})
    with ViewServer("replay", port=0, replay=replay_payload(rep)) as server:
        _open(browser, server.url)
        got = []
        for k in range(len(q)):
            browser.execute_script(f"window.ahrskitView.seek({k})")
            wait_for(lambda k=k: browser.execute_script(
                "return window.ahrskitView.lastSampleIndex()") == k)
            got.append(browser.execute_script(
                "const v = window.ahrskitView; return [v.threeQuat(), v.boardAxisEnu('x'), "
                "v.boardAxisEnu('y'), v.boardAxisEnu('z')]"))
    # yaw +90°: the board's x axis (forward) points north; roll +90°: its y axis points up
    np.testing.assert_allclose(got[0][1], [0, 1, 0], atol=1e-7)
    np.testing.assert_allclose(got[1][2], [0, 0, 1], atol=1e-7)
    for k, (q3, *axes) in enumerate(got):
        assert abs(np.dot(q3, enu_to_three(q[k]))) == pytest.approx(1.0, abs=1e-7)
        for axis, e in zip(axes, np.eye(3), strict=True):
            np.testing.assert_allclose(axis, quaternion.rotate(q[k], e), atol=1e-7)


@pytest.mark.slow  # a second browser: ~8 s
def test_page_without_webgl_says_so_and_still_follows(tmp_path):
    from ahrskit import quaternion

    driver = open_browser(tmp_path / "profile", webgl=False)
    try:
        with ViewServer("live", port=0) as server:
            _open(driver, server.url)
            q = quaternion.from_euler(0.3, 0.2, 0.1)
            server.feed.push([(0.0, q)])
            wait_for(lambda: driver.execute_script(SNAPSHOT)["i"] == 0, what="the sample")
            assert driver.execute_script("return window.ahrskitView.webgl") is False
            assert driver.find_element("id", "nowebgl").is_displayed()
            np.testing.assert_allclose(driver.execute_script(SNAPSHOT)["q"], q, atol=1e-12)
    finally:
        driver.quit()


def test_page_multisamples_unless_webgl_is_software(browser):
    """Headless Chromium renders WebGL with SwiftShader: no multisampling (it cost ~40 % of
    the frame), unless the address asks for it."""
    aa = "return window.ahrskitView.antialias"
    with ViewServer("live", port=0) as server:
        _open(browser, server.url)
        assert browser.execute_script(aa) is False
        _open(browser, server.url + "?antialias=1")
        assert browser.execute_script(aa) is True


def test_page_states_that_it_is_exposed_beyond_loopback(browser):
    with ViewServer("live", host="0.0.0.0", port=0) as server:
        _open(browser, server.url)
        banner = browser.find_element("id", "exposed")
        assert banner.is_displayed() and "reachable from other machines" in banner.text
    with ViewServer("live", port=0) as server:
        _open(browser, server.url)
        assert not browser.find_element("id", "exposed").is_displayed()


def test_replay_plays_broad_trial_with_reference_and_error(browser, tmp_path):
    rep = load_replay("tests/data/broad_excerpt.hdf5", "mekf")
    payload = replay_payload(rep)
    with ViewServer("replay", port=0, replay=payload, title="broad excerpt") as server:
        _open(browser, server.url)
        view = "window.ahrskitView"
        assert browser.execute_script(f"return {view}.replayLength()") == len(rep.quat)
        assert browser.execute_script(f"return {view}.errorPlotShown()")
        browser.execute_script(f"{view}.seek(1234)")
        wait_for(lambda: browser.execute_script(f"return {view}.lastSampleIndex()") == 1234)
        q, ref = browser.execute_script(f"return [{view}.lastQuat(), {view}.refQuat()]")
        np.testing.assert_allclose(q, rep.quat[1234], atol=1e-8)
        np.testing.assert_allclose(ref, rep.quat_ref[1234], atol=1e-8)
        browser.execute_script(f"{view}.seek(0); {view}.play()")
        moved = wait_for(lambda: browser.execute_script(f"return {view}.lastSampleIndex()") > 20,
                         timeout_s=10, what="playback")
        assert moved
        browser.save_screenshot(str(tmp_path / "replay.png"))


@pytest.mark.broad
def test_replay_of_a_full_broad_trial(browser, broad_dir, tmp_path):
    rep = load_replay(broad_dir / "07_undisturbed_fast_rotation_B.hdf5", "mekf")
    payload = replay_payload(rep)
    view = "window.ahrskitView"
    with ViewServer("replay", port=0, replay=payload, title="BROAD 07") as server:
        _open(browser, server.url)
        assert browser.execute_script(f"return {view}.errorPlotShown()")
        k = len(payload["index"]) // 2
        browser.execute_script(f"{view}.seek({k})")
        i = payload["index"][k]
        wait_for(lambda: browser.execute_script(f"return {view}.lastSampleIndex()") == i)
        q, ref = browser.execute_script(f"return [{view}.lastQuat(), {view}.refQuat()]")
        browser.save_screenshot(str(tmp_path / "broad07.png"))
    np.testing.assert_allclose(q, rep.quat[i], atol=1e-8)
    np.testing.assert_allclose(ref, rep.quat_ref[i], atol=1e-8)


def _serve(cmd: list[str], logs) -> tuple[subprocess.Popen, str]:
    """Start ``python -m ahrskit CMD`` (output to files in ``logs``) and return its address."""
    out, err = logs / "stdout.txt", logs / "stderr.txt"
    with open(out, "w") as fo, open(err, "w") as fe:
        proc = subprocess.Popen([sys.executable, "-m", "ahrskit", *cmd], stdout=fo, stderr=fe)

    def address():
        m = re.search(r"view: open (http://\S+)", err.read_text())
        if m is None and proc.poll() is not None:
            raise AssertionError(f"{cmd} exited {proc.returncode}: {err.read_text()[-2000:]}")
        return m and m.group(1)

    try:
        return proc, wait_for(address, timeout_s=60, what="the address of the page")
    except BaseException:
        _stop(proc)
        raise


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.mark.slow  # a fresh `ahrskit` process and the simulated calibration: ~15 s
def test_calibrate_simulate_view_fills_the_sphere(browser, tmp_path):
    proc, url = _serve(["calibrate", "--simulate", "--view", "--view-port", "0", "--sim-speed",
                        "4", "--out", str(tmp_path / "cal.json"), "--json"], tmp_path)
    try:
        _open(browser, url)
        count = "return window.ahrskitView.pointCount()"
        first = wait_for(lambda: browser.execute_script(count), what="magnetometer points")
        later = wait_for(lambda: (n := browser.execute_script(count)) > first + 100 and n,
                         what="more points")
        assert later > first
        browser.save_screenshot(str(tmp_path / "calibrate.png"))
    finally:
        _stop(proc)


@pytest.mark.slow  # a fresh `ahrskit` process: ~8 s (a minute when it compiles)
def test_live_simulate_view_command_serves_the_stream(browser, tmp_path):
    proc, url = _serve(["live", "--simulate", "--seconds", "20", "--view", "--view-port", "0",
                        "--json"], tmp_path)
    try:
        _open(browser, url)
        # the first run in a fresh checkout compiles the streaming kernel (up to a minute)
        snap = wait_for(lambda: (s := browser.execute_script(SNAPSHOT))["i"] > 50 and s,
                        timeout_s=120, what="50 samples")
        assert abs(np.linalg.norm(snap["q"]) - 1.0) < 1e-9
        counters = browser.execute_script(
            "return document.getElementById('counters').textContent")
        assert "received" in counters and "CRC errors" in counters
    finally:
        _stop(proc)
