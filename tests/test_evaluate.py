"""``ahrskit evaluate`` / ``ahrskit tune``: metrics, group means, JSON, Markdown, plots."""

from __future__ import annotations

import argparse
import json
import shutil

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ahrskit
from ahrskit import io, quaternion
from ahrskit.cli import evaluate as cli_evaluate
from ahrskit.cli import methods as cli_methods
from ahrskit.cli import tune as cli_tune
from ahrskit.io.broad import group_means, load_trial_groups
from ahrskit.metrics import broad_errors

METRICS = ("total_deg", "heading_deg", "inclination_deg")


def run_cli(argv, capsys):
    parser = argparse.ArgumentParser(prog="ahrskit")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in (cli_evaluate, cli_tune, cli_methods):
        module.add_parser(sub)
    args = parser.parse_args([str(a) for a in argv])
    code = args.func(args)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def independent_errors(q_est, q_ref, movement):
    """BROAD's three RMSEs (°) via SciPy rotations and a swing-twist split about up."""
    mask = np.asarray(movement, bool) & np.all(np.isfinite(q_ref), axis=1)
    est = Rotation.from_quat(np.asarray(q_est)[mask][:, [1, 2, 3, 0]])
    ref = Rotation.from_quat(np.asarray(q_ref)[mask][:, [1, 2, 3, 0]])
    err = est * ref.inv()  # error in the earth frame
    total = err.magnitude()
    up = err.apply([0.0, 0.0, 1.0])
    inclination = np.arccos(np.clip(up[:, 2], -1.0, 1.0))
    axis = np.cross([0.0, 0.0, 1.0], up)
    norm = np.linalg.norm(axis, axis=1, keepdims=True)
    axis = np.divide(axis, norm, out=np.zeros_like(axis), where=norm > 0)
    swing = Rotation.from_rotvec(axis * inclination[:, None])
    heading = (swing.inv() * err).magnitude()  # the rest is a rotation about up
    rms = lambda x: float(np.degrees(np.sqrt(np.mean(x**2))))  # noqa: E731
    return {
        "total_deg": rms(total),
        "heading_deg": rms(heading),
        "inclination_deg": rms(inclination),
    }


# ----------------------------------------------------------------- metrics and groups


def _ref(n=50, seed=3):
    rng = np.random.default_rng(seed)
    return quaternion.from_euler(
        rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-3, 3, n)
    )


def test_pure_heading_error_of_10_deg():
    ref = _ref()
    yaw10 = quaternion.from_euler(0.0, 0.0, np.radians(10.0))
    est = quaternion.multiply(yaw10, ref)  # rotated 10° about the earth's up axis
    e = broad_errors(est, ref)
    assert e["heading_deg"] == pytest.approx(10.0, abs=1e-9)
    assert e["inclination_deg"] == pytest.approx(0.0, abs=1e-6)
    assert e["total_deg"] == pytest.approx(10.0, abs=1e-9)
    assert independent_errors(est, ref, np.ones(50, bool)) == pytest.approx(e, abs=1e-6)


def test_pure_inclination_error_of_5_deg():
    ref = quaternion.from_euler(0.0, 0.0, np.linspace(-3, 3, 40))  # level, any heading
    est = quaternion.multiply(ref, quaternion.from_euler(np.radians(5.0), 0.0, 0.0))  # roll +5°
    e = broad_errors(est, ref)
    assert e["inclination_deg"] == pytest.approx(5.0, abs=1e-9)
    assert e["heading_deg"] == pytest.approx(0.0, abs=1e-6)
    assert e["total_deg"] == pytest.approx(5.0, abs=1e-9)
    assert independent_errors(est, ref, np.ones(40, bool)) == pytest.approx(e, abs=1e-6)


def test_independent_metrics_agree_on_random_errors(rng):
    ref = _ref(200)
    noise = Rotation.from_rotvec(rng.normal(0, 0.1, (200, 3)))
    est = quaternion.from_scipy(noise * quaternion.to_scipy(ref))
    movement = rng.random(200) < 0.7
    ref_nan = ref.copy()
    ref_nan[5] = np.nan
    got = broad_errors(est, ref_nan, movement)
    assert independent_errors(est, ref_nan, movement) == pytest.approx(got, abs=1e-9)


def test_group_means_by_hand():
    per_trial = {
        "a": {"total_deg": 1.0, "heading_deg": 0.5},
        "b": {"total_deg": 3.0, "heading_deg": 1.5},
        "c": {"total_deg": 8.0, "heading_deg": 2.0},
    }
    groups = {"a": ["all", "slow"], "b": ["all", "fast"], "c": ["all", "fast"], "z": ["gone"]}
    means = group_means(per_trial, groups)
    assert list(means) == ["all", "slow", "fast"]
    assert means["all"] == {"total_deg": 4.0, "heading_deg": pytest.approx(4.0 / 3.0)}
    assert means["fast"] == {"total_deg": 5.5, "heading_deg": 1.75}
    assert means["slow"] == per_trial["a"]


def test_trials_json_reader(tmp_path):
    path = tmp_path / "trials.json"
    path.write_text(json.dumps({"trials": {"t1": {"groups": ["all_trials", "slow"]}}}))
    assert load_trial_groups(path) == {"t1": ["all_trials", "slow"]}
    path.write_text("{}")
    with pytest.raises(ValueError, match=r"trials\.json.*not a BROAD trials\.json"):
        load_trial_groups(path)


# ----------------------------------------------------------------- evaluate on the excerpt


@pytest.fixture
def trial_dir(tmp_path, data_dir):
    """The excerpt as a BROAD-like folder with a trials.json."""
    folder = tmp_path / "trials"
    folder.mkdir()
    shutil.copy(data_dir / "broad_excerpt.hdf5", folder / "02_excerpt.hdf5")
    groups = {"02_excerpt": {"groups": ["all_trials", "undisturbed", "slow"]}}
    (folder / "trials.json").write_text(json.dumps({"trials": groups}))
    return folder


def test_evaluate_json_is_exact_and_matches_independent_metrics(trial_dir, tmp_path, capsys):
    saved = tmp_path / "results.json"
    code, out, _ = run_cli(
        ["evaluate", trial_dir, "--method", "vqf", "--method", "imufusion", "--json",
         "--jobs", "1", "--save", saved],
        capsys,
    )  # fmt: skip
    assert code == 0
    doc = json.loads(out)
    assert json.loads(saved.read_text()) == doc
    assert set(doc) == {"trials", "groups", "mean"}
    assert list(doc["trials"]) == ["02_excerpt"]
    assert set(doc["groups"]) == {"all_trials", "undisturbed", "slow"}
    rec = io.load(trial_dir / "02_excerpt.hdf5")
    for method in ("vqf", "imufusion"):
        got = doc["trials"]["02_excerpt"][method]
        assert set(got) == set(METRICS)
        est = ahrskit.estimate(rec.gyr, rec.acc, rec.mag, **rec.timing(), method=method)
        assert independent_errors(est.quat, rec.quat_ref, rec.movement) == pytest.approx(
            got, abs=1e-6
        )
        assert doc["mean"][method] == got == doc["groups"]["slow"][method]


def test_evaluate_method_with_preset(trial_dir, capsys):
    _, out, _ = run_cli(
        ["evaluate", trial_dir, "--method", "paper-ekf:paper", "--method", "paper-ekf",
         "--json", "--jobs", "1"],
        capsys,
    )  # fmt: skip
    got = json.loads(out)["trials"]["02_excerpt"]
    rec = io.load(trial_dir / "02_excerpt.hdf5")
    for name, preset in (("paper-ekf:paper", "paper"), ("paper-ekf", None)):
        est = ahrskit.estimate(rec.gyr, rec.acc, rec.mag, **rec.timing(), method="paper-ekf",
                               preset=preset)  # fmt: skip
        assert got[name] == pytest.approx(broad_errors(est.quat, rec.quat_ref, rec.movement))
    assert got["paper-ekf:paper"] != got["paper-ekf"]


def test_evaluate_markdown_tables_and_plots(trial_dir, tmp_path, capsys):
    code, out, _ = run_cli(
        ["evaluate", trial_dir / "02_excerpt.hdf5", "--method", "vqf", "--markdown",
         "--jobs", "1", "--plot", tmp_path / "figs"],
        capsys,
    )  # fmt: skip
    assert code == 0
    lines = out.splitlines()
    assert lines[:3] == ["| trial | vqf |", "| --- | ---: |", lines[2]]
    assert lines[2].startswith("| 02_excerpt | ") and "**" not in lines[2]  # one method
    assert lines[4] == "| group | vqf |"
    assert lines[6].startswith("| all_trials | ") and "**mean (1 trials)**" in lines[-3]
    figs = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert "02_excerpt_errors.png" in figs and "group_slow.png" in figs and "mean.png" in figs
    assert all((tmp_path / "figs" / f).stat().st_size > 1000 for f in figs)
    code, out, _ = run_cli(["evaluate", trial_dir, "--method", "vqf", "--jobs", "1"], capsys)
    assert "RMSE per trial" in out and "02_excerpt" in out and "Mean RMSE per group" in out


def test_evaluate_param_overrides_change_results(trial_dir, capsys):
    base = ["evaluate", trial_dir, "--method", "vqf", "--json", "--jobs", "1"]
    _, out_a, _ = run_cli(base, capsys)
    _, out_b, _ = run_cli([*base, "--param", "vqf.tau_acc_s=0.3"], capsys)
    a = json.loads(out_a)["mean"]["vqf"]["total_deg"]
    b = json.loads(out_b)["mean"]["vqf"]["total_deg"]
    assert a != b


@pytest.mark.parametrize(
    ("param", "pattern"),
    [
        ("vqf.nope=1", "has no parameter 'nope'"),
        ("imufusion.gain=0.1", "method 'imufusion' is not evaluated"),
        ("tau_acc_s=1", "expected M.name=value"),
    ],
)
def test_evaluate_rejects_bad_params(trial_dir, capsys, param, pattern):
    with pytest.raises(ValueError, match=pattern):
        run_cli(["evaluate", trial_dir, "--method", "vqf", "--param", param], capsys)


def test_parse_value_follows_the_default_type():
    assert cli_evaluate.parse_value("3", 1.0) == 3.0 and isinstance(
        cli_evaluate.parse_value("3", 1.0), float
    )
    assert cli_evaluate.parse_value("false", True) is False
    assert cli_evaluate.parse_value("none", 2.0) is None
    assert cli_evaluate.parse_value("7", 0) == 7
    with pytest.raises(ValueError, match="true/false"):
        cli_evaluate.parse_value("maybe", True)


def test_methods_listing(capsys):
    code, out, _ = run_cli(["methods", "--json"], capsys)
    rows = {r["name"]: r for r in json.loads(out)}
    assert code == 0
    assert rows["vqf"]["installed"] and rows["vqf"]["stream"]
    assert rows["vqf-offline"]["installed"] and not rows["vqf-offline"]["stream"]
    assert set(rows) >= {"paper-ekf", "imufusion", "ahrs-ekf"}


# ----------------------------------------------------------------- tune


def test_coordinate_search_finds_the_grid_minimum():
    calls = []

    def score(cands):
        calls.extend(cands)
        return [(np.log10(c["a"]) - 0.5) ** 2 + (c["b"] - 3.0) ** 2 for c in cands]

    ranges = [cli_tune.Range("a", 0.1, 100.0, log=True), cli_tune.Range("b", 0.0, 6.0)]
    best, value, history = cli_tune.coordinate_search(
        score, ranges, {"a": 1.0, "b": 0.0}, iterations=6, points=5
    )
    assert best["b"] == pytest.approx(3.0)
    assert abs(np.log10(best["a"]) - 0.5) < 0.2
    assert value == pytest.approx(min(s for _, s in history))
    keys = [tuple(sorted(c.items())) for c in calls]
    assert len(keys) == len(set(keys))  # nothing scored twice
    again = cli_tune.coordinate_search(score, ranges, {"a": 1.0, "b": 0.0}, iterations=6, points=5)
    assert again[0] == best  # deterministic


def test_parse_range_errors():
    defaults = {"tau_acc_s": 3.0, "rest_bias_est_enabled": True, "n": 2}
    assert cli_tune.parse_range("tau_acc_s=1:9:log", defaults, "vqf") == cli_tune.Range(
        "tau_acc_s", 1.0, 9.0, True
    )
    assert cli_tune.parse_range("n=1:5", defaults, "m").integer
    for text, pattern in [
        ("tau_acc_s=1", "expected name=lo:hi"),
        ("nope=1:2", "has no parameter 'nope'"),
        ("rest_bias_est_enabled=0:1", "not numeric"),
        ("tau_acc_s=5:1", "lo < hi"),
        ("tau_acc_s=0:1:log", "lo > 0"),
    ]:
        with pytest.raises(ValueError, match=pattern):
            cli_tune.parse_range(text, defaults, "vqf")


def test_tune_writes_a_file_that_evaluate_reads(trial_dir, tmp_path, capsys):
    out_file = tmp_path / "best.json"
    code, out, _ = run_cli(
        ["tune", trial_dir, "--method", "vqf", "--param", "tau_acc_s=0.5:20:log",
         "--iterations", "1", "--grid", "3", "--jobs", "1", "--out", out_file],
        capsys,
    )  # fmt: skip
    assert code == 0
    doc = json.loads(out_file.read_text())
    assert json.loads(out) == doc
    assert set(doc) >= {"method", "params", "score_deg", "trials", "command"}
    assert doc["method"] == "vqf" and doc["trials"] == ["02_excerpt"]
    assert set(doc["params"]) == {"tau_acc_s"}
    assert 0.5 <= doc["params"]["tau_acc_s"] <= 20.0
    assert (
        doc["command"].startswith("ahrskit tune ")
        and "--param tau_acc_s=0.5:20:log" in (doc["command"])
    )
    _, out2, _ = run_cli(["evaluate", trial_dir, "--params", out_file, "--json", "--jobs", "1"],
                         capsys)  # fmt: skip
    result = json.loads(out2)["mean"]["vqf"]["total_deg"]
    assert result == pytest.approx(doc["score_deg"], abs=1e-12)
    # the default (3 s) was a candidate, so the tuned score is no worse
    _, out3, _ = run_cli(["evaluate", trial_dir, "--method", "vqf", "--json", "--jobs", "1"],
                         capsys)  # fmt: skip
    assert doc["score_deg"] <= json.loads(out3)["mean"]["vqf"]["total_deg"] + 1e-12


# ----------------------------------------------------------------- acceptance on BROAD


@pytest.mark.broad
@pytest.mark.slow
def test_evaluate_broad_matches_independent_metrics_and_vqf_itself(broad_dir, capsys):
    vqf = pytest.importorskip("vqf")
    methods = ["paper-ekf", "vqf", "imufusion"]
    argv = ["evaluate", broad_dir, "--json"]
    for m in methods:
        argv += ["--method", m]
    code, out, _ = run_cli(argv, capsys)
    assert code == 0
    doc = json.loads(out)
    assert len(doc["trials"]) == 12
    assert {"all_trials", "undisturbed", "disturbed"} <= set(doc["groups"])
    direct_vqf = []
    for path in io.expand_paths([broad_dir]):
        rec = io.load(path)
        for m in methods:
            est = ahrskit.estimate(rec.gyr, rec.acc, rec.mag, **rec.timing(), method=m)
            ref = independent_errors(est.quat, rec.quat_ref, rec.movement)
            assert doc["trials"][path.stem][m] == pytest.approx(ref, abs=1e-6), (path.stem, m)
        q = vqf.VQF(1.0 / rec.rate_hz).updateBatch(rec.gyr, rec.acc, rec.mag)["quat9D"]
        direct_vqf.append(independent_errors(q, rec.quat_ref, rec.movement)["total_deg"])
    assert doc["mean"]["vqf"]["total_deg"] == pytest.approx(np.mean(direct_vqf), abs=0.05)
    assert doc["mean"]["vqf"]["total_deg"] == pytest.approx(1.695, abs=0.05)  # lead's figure
    for m in methods:
        mean = np.mean([doc["trials"][t][m]["total_deg"] for t in doc["trials"]])
        assert doc["mean"][m]["total_deg"] == pytest.approx(mean, abs=1e-12)


def test_evaluate_needs_a_reference(tmp_path, capsys):
    path = tmp_path / "capture.csv"
    rows = "\n".join(f"{k / 100},0,0,0,0,0,9.81" for k in range(50))
    path.write_text(
        "t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2\n" + rows
    )
    with pytest.raises(ValueError, match=r"capture\.csv: no reference orientation"):
        run_cli(["evaluate", path, "--method", "vqf", "--jobs", "1"], capsys)


def test_evaluate_on_a_dask_scheduler(trial_dir, capsys):
    distributed = pytest.importorskip("distributed")
    base = ["evaluate", trial_dir, "--method", "vqf", "--method", "imufusion", "--json"]
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        _, out, _ = run_cli([*base, "--dask", cluster.scheduler_address], capsys)
    _, local, _ = run_cli([*base, "--jobs", "1"], capsys)
    assert json.loads(out) == json.loads(local)


def test_evaluate_applies_a_calibration_file(trial_dir, tmp_path, capsys):
    from ahrskit.calibration import ImuCalibration

    base = ["evaluate", trial_dir / "02_excerpt.hdf5", "--method", "mekf", "--json", "--jobs", "1"]
    _, plain, _ = run_cli(base, capsys)
    ImuCalibration(gyro_offset_rad_s=np.zeros(3), accel_offset_m_s2=np.zeros(3)).save(
        tmp_path / "zero.json"
    )
    _, same, _ = run_cli([*base, "--calibration", tmp_path / "zero.json"], capsys)
    ImuCalibration(gyro_offset_rad_s=[0.05, -0.05, 0.05], accel_offset_m_s2=np.zeros(3)).save(
        tmp_path / "offset.json"
    )
    _, shifted, _ = run_cli([*base, "--calibration", tmp_path / "offset.json"], capsys)
    total = [json.loads(o)["mean"]["mekf"]["total_deg"] for o in (plain, same, shifted)]
    assert total[0] == total[1] and total[2] != total[0]


def test_evaluate_plot_draws_the_diagnostics(trial_dir, tmp_path):
    from ahrskit.parallel import evaluate_task

    res = evaluate_task(trial_dir / "02_excerpt.hdf5", "mekf", {}, want_series=True)
    assert set(res["diagnostics"]) == {"gyr_bias", "rest", "acc_rejected", "mag_disturbed"}
    assert res["diagnostics"]["gyr_bias"].shape == (res["t_s"].shape[0], 3)
    from ahrskit.plots import plot_error_series

    path = plot_error_series(tmp_path / "e.png", res["t_s"], {"mekf": res["series"]}, "t",
                             {"mekf": res["diagnostics"]})
    assert path.stat().st_size > 1000


def test_markdown_marks_the_best_method_of_each_row():
    from ahrskit.cli.evaluate_tables import markdown_table

    a = {"total_deg": 1.0, "heading_deg": 0.5, "inclination_deg": 0.7}
    b = {"total_deg": 2.0, "heading_deg": 0.2, "inclination_deg": 0.7}
    doc = {"trials": {"t1": {"a": a, "b": b}, "t2": {"a": b, "b": a}},
           "groups": {"g": {"a": a, "b": b}}, "mean": {"a": a, "b": b}}
    lines = markdown_table(doc).splitlines()
    assert lines[2] == "| t1 | **1.00** / 0.50 / **0.70** | 2.00 / **0.20** / **0.70** |"
    assert lines[3] == "| t2 | 2.00 / **0.20** / **0.70** | **1.00** / 0.50 / **0.70** |"
    assert lines[7] == "| g | **1.00** / 0.50 / **0.70** | 2.00 / **0.20** / **0.70** |"
    assert lines[8].startswith("| **mean (2 trials)** | **1.00** / 0.50")


def test_evaluate_keeps_the_good_trials_when_one_is_corrupt(trial_dir, tmp_path, capsys):
    import shutil

    shutil.copy(trial_dir / "02_excerpt.hdf5", trial_dir / "03_copy.hdf5")
    (trial_dir / "04_corrupt.hdf5").write_bytes(b"not an HDF5 file")
    saved = tmp_path / "results.json"
    argv = ["evaluate", trial_dir, "--method", "mekf", "--json", "--save", saved]
    for jobs in ("1", "2"):
        code, out, err = run_cli([*argv, "--jobs", jobs], capsys)
        assert code == 1
        assert "1 of 3 failed" in err and "04_corrupt.hdf5 [mekf]: ValueError: " in err
        doc = json.loads(saved.read_text())
        assert json.loads(out) == doc and list(doc["trials"]) == ["02_excerpt", "03_copy"]
        assert doc["trials"]["02_excerpt"] == doc["trials"]["03_copy"]
        assert doc["mean"]["mekf"] == doc["trials"]["02_excerpt"]["mekf"]
        assert [f["item"] for f in doc["failed"]] == [f"{trial_dir / '04_corrupt.hdf5'} [mekf]"]


def test_tune_drops_a_corrupt_trial_and_says_so(trial_dir, tmp_path, capsys):
    (trial_dir / "04_corrupt.hdf5").write_bytes(b"")
    out_file = tmp_path / "best.json"
    code, _, err = run_cli(
        ["tune", trial_dir, "--method", "vqf", "--param", "tau_acc_s=0.5:20:log",
         "--iterations", "1", "--grid", "3", "--out", out_file],
        capsys,
    )  # fmt: skip
    assert code == 1 and "04_corrupt.hdf5" in err
    doc = json.loads(out_file.read_text())
    assert doc["trials"] == ["02_excerpt"] and "04_corrupt.hdf5" in doc["failed"][0]["item"]


def test_jobs_option_takes_auto_or_a_positive_count(trial_dir, capsys):
    from ahrskit.cli.evaluate import parse_jobs

    assert parse_jobs("auto") is None and parse_jobs("3") == 3
    with pytest.raises(argparse.ArgumentTypeError, match="positive integer or auto"):
        parse_jobs("0")


def test_evaluate_and_tune_read_a_csv_with_a_column_map(tmp_path, capsys):
    """--map on evaluate and tune: a CSV with its own headers (gyro °/s, acc g, reference
    quaternion) scores the same as the recording it was written from."""
    from ahrskit.cli.main import main
    from tests.conftest import DATA

    rec = io.load(DATA / "broad_excerpt.hdf5")
    n = 800
    cols = np.c_[np.arange(n) / rec.rate_hz, np.degrees(rec.gyr[:n]), rec.acc[:n] / 9.80665,
                 rec.quat_ref[:n]]
    header = "time,GX,GY,GZ,AX,AY,AZ,QW,QX,QY,QZ"
    path = tmp_path / "own.csv"
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in r)
                                            for r in cols) + "\n")
    names = {"t_s": "time", **{f"gyr_{a}_dps": f"G{a.upper()}" for a in "xyz"},
             **{f"acc_{a}_g": f"A{a.upper()}" for a in "xyz"},
             **{f"quat_ref_{c}": f"Q{c.upper()}" for c in "wxyz"}}
    maps = [f"--map={k}={v}" for k, v in names.items()]
    assert main(["evaluate", str(path), "--method", "mekf-6d", "--jobs", "1", "--json",
                 *maps]) == 0
    got = json.loads(capsys.readouterr().out)["trials"]["own"]["mekf-6d"]
    est = ahrskit.estimate(rec.gyr[:n], rec.acc[:n], t_s=np.arange(n) / rec.rate_hz,
                           method="mekf-6d")
    want = broad_errors(est.quat, rec.quat_ref[:n], None)
    assert got["inclination_deg"] == pytest.approx(want["inclination_deg"], rel=1e-6)
    assert main(["evaluate", str(path), "--method", "mekf-6d", "--jobs", "1"]) == 2  # no map
    capsys.readouterr()
    out = tmp_path / "tuned.json"
    assert main(["tune", str(path), "--method", "mekf-6d", "--param",
                 "gyr_noise_rad_s_sqrt_hz=0.001:0.01", "--iterations", "1", "--grid", "3",
                 "--jobs", "1", "--out", str(out), *maps]) == 0
    assert json.loads(out.read_text())["method"] == "mekf-6d"
