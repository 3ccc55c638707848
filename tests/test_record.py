"""The commands over the pseudo-terminal simulator: record (fault identity, file contents,
SIGTERM / SIGKILL), live and the guided calibration."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ahrskit.cli import calibrate_device, live, record
from ahrskit.devices import DeviceReader
from ahrskit.devices.faults import FaultInjector, FaultSpec
from ahrskit.devices.protocol import encode_hello, encode_sample
from ahrskit.devices.session import SIM_RATE_HZ, simulated_config
from ahrskit.devices.simulator import hello_for, simulated_counts
from ahrskit.io import load
from ahrskit.sensors import counts_to_si, device

FAULTS = "drop=0.01,corrupt=0.01,garbage=0.01,seed=1"
#: Runs one command without the other subcommands (their modules are not needed here).
RUNNER = (
    "import argparse, sys\n"
    "from ahrskit.cli import record\n"
    "p = argparse.ArgumentParser(); s = p.add_subparsers()\n"
    "record.add_parser(s)\n"
    "a = p.parse_args(sys.argv[1:]); sys.exit(a.func(a))\n"
)


def cli(module, argv):
    parser = argparse.ArgumentParser()
    module.add_parser(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def expected_stream(spec: FaultSpec, seconds: float, name: str = "MPU9250"):
    """What the simulated board sends for these options: counts, config, lost sequence numbers."""
    rng = np.random.default_rng(spec.seed)
    cfg = simulated_config(name, rng)
    counts = simulated_counts(cfg, seconds, SIM_RATE_HZ, rng)
    n = len(counts)
    injector = FaultInjector(spec)
    injector.apply(encode_hello(hello_for(cfg)), protect=True)
    frame = encode_sample(0, 0, (0, 0, 0), (0, 0, 0))
    for k in range(n):
        injector.apply(frame, protect=k == n - 1, seq=k)
    lost = set(injector.injected.dropped_seq) | set(injector.injected.corrupt_seq)
    return cfg, counts, lost, injector.injected


def test_record_simulated_faults_identity_and_file_contents(tmp_path, capsys):
    out = tmp_path / "x.h5"
    argv = ["record", "--simulate", "--seconds", "5", "--faults", FAULTS, "--out", str(out)]
    assert cli(record, [*argv, "--json", "--sim-speed", "25"]) == 0
    summary = json.loads(capsys.readouterr().out)
    inj = summary["injected"]
    assert inj["dropped"] + inj["corrupt"] > 0
    assert summary["dropped"] == inj["dropped"] + inj["corrupt"]
    assert summary["crc_errors"] == inj["corrupt"]
    assert summary["received"] == summary["samples_written"] == 500 - summary["dropped"]
    assert summary["resyncs"] >= 1
    # the file holds exactly the frames that arrived intact, with the values sent
    cfg, counts, lost, injected = expected_stream(FaultSpec.parse(FAULTS), 5.0)
    assert (injected.dropped, injected.corrupt) == (inj["dropped"], inj["corrupt"])
    rec = load(out)
    kept = np.array([k for k in range(500) if k not in lost])
    assert np.array_equal(rec.meta["seq"], kept)
    si = counts_to_si(cfg, counts.gyr, counts.acc, counts.mag)
    assert np.allclose(rec.gyr, si.gyr[kept]) and np.allclose(rec.acc, si.acc[kept])
    assert np.allclose(rec.mag, si.mag[kept])
    assert np.allclose(rec.t_s, 0.25 + kept * 0.01)
    assert rec.meta["device"] == cfg.to_dict()


def test_record_csv_mpu6050(tmp_path, capsys):
    out = tmp_path / "x.csv"
    argv = ["record", "--simulate", "--device", "MPU6050", "--seconds", "1", "--out", str(out)]
    assert cli(record, [*argv, "--json", "--sim-speed", "20"]) == 0
    summary = json.loads(capsys.readouterr().out)
    rec = load(out)
    assert len(rec) == summary["samples_written"] == 100 and rec.mag is None
    assert summary["dropped"] == summary["crc_errors"] == 0


def start_recording(tmp_path, *extra):
    out = tmp_path / "killed.h5"
    cmd = [sys.executable, "-c", RUNNER, "record", "--simulate", "--seconds", "60"]
    proc = subprocess.Popen(
        [*cmd, "--out", str(out), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 40.0
    n = 0
    while time.monotonic() < deadline and n < 30:
        time.sleep(0.2)
        try:
            n = len(load(out))
        except (ValueError, OSError):
            n = 0
    return proc, out, n


def test_sigkill_leaves_a_readable_file(tmp_path):
    proc, out, n_before = start_recording(tmp_path)
    try:
        assert n_before >= 30, "the recording did not start"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=10)
    rec = load(out)
    assert len(rec) >= n_before
    assert np.array_equal(rec.meta["seq"], np.arange(len(rec)))


def test_sigterm_closes_the_file_and_prints_the_summary(tmp_path):
    proc, out, n_before = start_recording(tmp_path, "--json")
    try:
        assert n_before >= 30, "the recording did not start"
    finally:
        proc.send_signal(signal.SIGTERM)
        stdout, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    summary = json.loads(stdout)
    assert summary["interrupted"] is True
    assert summary["samples_written"] == len(load(out)) >= n_before


def test_live_simulated(capsys):
    argv = ["live", "--simulate", "--seconds", "2", "--sim-speed", "10", "--json"]
    assert cli(live, [*argv, "--faults", "drop=0.02,seed=4"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["updates"] == summary["received"] > 150
    assert summary["dropped"] == summary["injected"]["dropped"]
    assert all(abs(a) <= 180 for a in summary["euler_deg"])


def test_calibrate_simulated(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    calibrate_device.add_arguments(parser)
    out = tmp_path / "cal" / "calibration.json"
    args = parser.parse_args(
        ["--simulate", "--sim-speed", "50", "--out", str(out), "--json", "--faults", "seed=2"]
    )
    assert calibrate_device.run(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["all_ok"] and summary["samples"] == {"still": 100, "rot_z": 2000, "rot_y": 2000}
    assert out.is_file() and all(os.path.isfile(p) for p in summary["plots"])
    # the simulated board's hard iron is found (paper's min/max over the two turns)
    cfg = simulated_config("MPU9250", np.random.default_rng(2))
    truth = calibrate_device._SimulatedMotions(cfg, 2).field.hard_iron
    assert np.allclose(summary["mag"]["hard_iron_ut"], truth, atol=2.0)
    # without --json the fitted values are printed, each with its unit in its name
    lines = calibrate_device.fitted_lines(summary)
    hard = next(line for line in lines if line.startswith("mag hard_iron_ut"))
    printed = [float(v) for v in hard.split("[")[1].rstrip("]").split(",")]
    assert np.allclose(printed, summary["mag"]["hard_iron_ut"], rtol=1e-3)
    assert any(line.startswith("gyro_offset_rad_s") for line in lines)


class _Bytes:
    finished = False

    def __init__(self, data):
        self.data = data

    def read(self):
        out, self.data = self.data, b""
        return out

    def write(self, data):
        pass


def test_reader_detects_i2cdevlib_text_and_uses_the_fallback_config():
    lines = b"".join(b"a/g:\t0\t0\t16384\t131\t0\t-131\r\n" for _ in range(12))
    reader = DeviceReader(_Bytes(b"garbage\r\n" + lines), fallback=device("MPU6050"))
    block = reader.poll()
    assert reader.fmt == "text" and reader.config_assumed
    assert len(block) == 12 and block.mag is None
    assert np.allclose(block.acc[:, 2], 9.80665)
    assert np.allclose(block.gyr[:, 0], np.radians(131 / 131.072))  # 32768 / 250 LSB per °/s
    assert reader.stats.unparseable_lines == 1


def test_session_option_errors():
    from ahrskit.devices.session import open_session

    with pytest.raises(ValueError, match="exactly one"):
        open_session()
    with pytest.raises(ValueError, match="needs --simulate"):
        open_session(port="/dev/null", faults="drop=0.1")


def test_disconnect_ends_the_stream_with_every_sample_received():
    import threading

    from ahrskit.devices.session import open_session

    session = open_session(simulate=True, seconds=None)  # endless random motion
    timer = threading.Timer(0.6, session.simulator.stop)  # "unplug" the board
    timer.start()
    try:
        seq = np.concatenate([b.seq for b in session.blocks(seconds=10)])
    finally:
        timer.join()
        session.close()
    assert session.disconnected
    assert len(seq) == session.summary()["received"] > 20
    assert np.array_equal(seq, np.arange(len(seq)))


def test_live_param_overrides():
    items = ["paper-ekf.sigma_gyr=0.5", "mekf.other=2", "paper-ekf.mode=fast"]
    assert live.method_overrides("paper-ekf", items) == {"sigma_gyr": 0.5, "mode": "fast"}
    with pytest.raises(ValueError, match=r"METHOD\.name=value"):
        live.method_overrides("paper-ekf", ["sigma_gyr=0.5"])


def test_live_path_equals_offline_estimate():
    import ahrskit
    from ahrskit import sim
    from ahrskit.cli.live import _Attitude
    from ahrskit.devices.session import open_simulated_session
    from ahrskit.devices.simulator import CountBlock

    rng = np.random.default_rng(5)
    cfg = simulated_config("MPU9250", rng)
    traj = sim.random_motion(10.0, 100, rng, max_tilt_deg=40)
    cap = sim.simulate_imu(traj, cfg, sim.datasheet_errors(cfg.name, rng), sim.MagneticField(), rng)
    counts = CountBlock(acc=cap.acc_counts, gyr=cap.gyr_counts, mag=cap.mag_counts)
    session = open_simulated_session(cfg, counts, speed=50)
    att, quats = None, []
    try:
        for block in session.blocks():
            att = att or _Attitude("paper-ekf", session.reader.rate_hz, {})
            quats += [q.copy() for _, q in att.feed(block)]
    finally:
        session.close()
    si = cap.si()
    offline = ahrskit.estimate(si.gyr, si.acc, si.mag, rate_hz=100.0, method="paper-ekf").quat
    assert len(quats) == len(cap)
    assert np.max(np.abs(np.array(quats) - offline)) < 1e-9


def test_live_applies_a_calibration():
    import ahrskit
    from ahrskit.calibration import ImuCalibration
    from ahrskit.cli.live import _Attitude
    from ahrskit.devices.reader import SampleBlock

    rng = np.random.default_rng(8)
    n = 200
    gyr = rng.normal(0.0, 0.05, (n, 3))
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1)) + rng.normal(0.0, 0.05, (n, 3))
    mag = np.tile([0.0, 20.0, -40.0], (n, 1))
    t_s = np.arange(n) / 100.0
    cal = ImuCalibration(gyro_offset_rad_s=[0.02, -0.01, 0.03], accel_offset_m_s2=[0.1, 0, 0])
    block = SampleBlock(t_s=t_s, gyr=gyr, acc=acc, mag=mag, seq=np.arange(n),
                        status=np.zeros(n, dtype=np.uint8))
    att = _Attitude("paper-ekf", 100.0, {}, cal)
    quats = np.array([q for _, q in att.feed(block)])
    ref = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, calibration=cal, method="paper-ekf").quat
    assert np.allclose(quats, ref, atol=1e-12)
    plain = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method="paper-ekf").quat
    assert not np.allclose(quats, plain, atol=1e-6)


def test_record_simulate_stores_the_true_orientation_and_evaluate_uses_it(tmp_path, capsys):
    """record --simulate → evaluate end to end: errors against the simulator's truth."""
    import h5py

    from ahrskit.cli import evaluate

    spec = "drop=0.02,corrupt=0.02,garbage=0.02,seed=3"
    _, counts, lost, _ = expected_stream(FaultSpec.parse(spec), 20.0)
    kept = np.array([k for k in range(len(counts)) if k not in lost])
    for name in ("run.csv", "run.h5"):
        argv = ["record", "--simulate", "--seconds", "20", "--faults", spec, "--sim-speed", "50"]
        assert cli(record, [*argv, "--out", str(tmp_path / name), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["reference"] == "simulator truth"
    for name in ("run.csv", "run.h5"):
        assert np.array_equal(load(tmp_path / name).quat_ref, counts.quat[kept])
    with h5py.File(tmp_path / "run.h5") as h5:
        assert np.array_equal(h5["quat_ref"][()], counts.quat[kept])
    assert cli(evaluate, ["evaluate", str(tmp_path / "run.csv"), "--method", "mekf", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["trials"]["run"]["mekf"]["total_deg"] < 3.0
