"""``ahrskit formats`` and the input options every file-reading command can share."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from ahrskit.cli.common import add_input_arguments, load_from_args, parse_column_map
from ahrskit.cli.main import main


def test_formats_lists_every_format_with_its_extra(capsys):
    assert main(["formats", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    by_name = {r["name"]: r for r in rows}
    assert {"ahrskit HDF5", "ahrskit CSV", "PX4 ULog", "ROS bag", "ArduPilot DataFlash",
            "phone logger", "EuRoC / ASL"} <= set(by_name)
    assert by_name["PX4 ULog"]["extra"] == "ulog"
    assert by_name["PX4 ULog"]["install"] == ".venv/bin/pip install -e '.[ulog]'"
    assert by_name["ahrskit HDF5"]["writes"] == ["recording", "estimate"]


def test_formats_table_keeps_the_extra_brackets(capsys):
    assert main(["formats"]) == 0
    out = capsys.readouterr().out
    assert "ULog" in out and "'.[ulog]'" in out  # rich markup did not eat [ulog]


def _parser():
    p = argparse.ArgumentParser()
    add_input_arguments(p)
    return p


def test_map_and_strict_reach_load(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("ms,AccX,AccY,AccZ,GyroX,GyroY,GyroZ\n0,0,0,1,10,0,0\n10,0,0,1,10,0,0\n"
                    "20,0,0\n30,0,0,1,10,0,0\n")
    args = _parser().parse_args(["--map", "t_ms=ms", "--map", "gyr_x_dps=GyroX",
                                 "--map", "gyr_y_dps=GyroY", "--map", "gyr_z_dps=GyroZ"])
    rec = load_from_args(args, path)
    assert np.allclose(rec.gyr[:, 0], np.radians(10)) and len(rec) == 3
    assert np.allclose(rec.acc[:, 2], 9.80665)  # unit-less AccZ ≈ 1: g, from the magnitudes
    strict = _parser().parse_args(["--strict", "--map", "t_ms=ms", "--map", "gyr_x_dps=GyroX",
                                   "--map", "gyr_y_dps=GyroY", "--map", "gyr_z_dps=GyroZ"])
    with pytest.raises(ValueError, match=r"line 4: .*cut short"):
        load_from_args(strict, path)


def test_bad_map_item_is_named():
    with pytest.raises(ValueError, match=r"--map 'AccX': expected NAME=COLUMN"):
        parse_column_map(["AccX"])
