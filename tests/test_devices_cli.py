"""The device commands refuse what they cannot do before any work starts: an existing
recording (without --force), an unusable output path, and impossible durations or speeds."""

from __future__ import annotations

import argparse
import json

import pytest

from ahrskit.cli import record
from ahrskit.cli.main import main
from ahrskit.io import load


def cli(argv):
    parser = argparse.ArgumentParser()
    record.add_parser(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def record_sim(out, *extra, seconds="0.5"):
    argv = ["record", "--simulate", "--seconds", seconds, "--sim-speed", "50", "--json"]
    return cli([*argv, "--out", str(out), *extra])


def test_record_refuses_to_replace_an_existing_recording(tmp_path, capsys):
    out = tmp_path / "run.h5"
    assert record_sim(out, seconds="2") == 0
    capsys.readouterr()
    assert len(load(out)) == 200
    with pytest.raises(ValueError, match="exists; pass --force"):
        record_sim(out, seconds="1")
    assert len(load(out)) == 200  # yesterday's recording is intact
    assert record_sim(out, "--force", seconds="1") == 0
    assert json.loads(capsys.readouterr().out)["samples_written"] == len(load(out)) == 100


def test_record_checks_the_output_folder_before_opening_the_device(tmp_path, capsys):
    missing = tmp_path / "no" / "such" / "run.h5"
    # exit 2 with the fix named, at once (the simulator would take 60 s of wall time)
    argv = ["record", "--simulate", "--seconds", "60", "--out", str(missing)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "mkdir -p" in err
    assert not missing.parent.exists()
    (tmp_path / "d.h5").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        record_sim(tmp_path / "d.h5")
    with pytest.raises(ValueError, match="unknown recording suffix"):
        record_sim(tmp_path / "run.txt")


def test_record_refuses_an_unwritable_folder(tmp_path, monkeypatch):
    # as root every folder is writable: let os.access answer as for a read-only folder
    monkeypatch.setattr(record.os, "access", lambda path, mode: False)
    with pytest.raises(ValueError, match="is not writable"):
        record_sim(tmp_path / "run.h5")


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--seconds", "-5", "--seconds must be a positive finite number of seconds"),
        ("--seconds", "0", "--seconds must be a positive finite number"),
        ("--seconds", "nan", "--seconds must be a positive finite number"),
        ("--seconds", "inf", "--seconds must be a positive finite number"),
        ("--seconds", "ten", "--seconds must be a number of seconds"),
        ("--sim-speed", "0", "--sim-speed must be a positive finite number"),
        ("--sim-speed", "-1", "--sim-speed must be a positive finite number"),
        ("--baud", "0", "--baud must be positive"),
    ],
)
def test_device_options_refuse_impossible_values(tmp_path, capsys, option, value, message):
    out = tmp_path / "run.h5"
    argv = ["record", "--simulate", "--out", str(out), f"{option}={value}"]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()
