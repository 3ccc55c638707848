"""The README's first screen works as written; doc snippets marked runnable run; links resolve.

A ```python block right after a ``<!-- runnable -->`` line in README.md or docs/*.md is
executed in a folder holding ``my.csv``, written in the README's own CSV example format.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from ahrskit.cli.main import main
from ahrskit.io import load
from tests.conftest import DATA

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUNNABLE = re.compile(r"<!-- runnable -->\s*\n```python\n(.*?)\n```", re.DOTALL)
LINK = re.compile(r"\]\(([^)#\s]+)(#[^)]*)?\)")


def _snippets():
    for path in DOCS:
        for k, match in enumerate(RUNNABLE.finditer(path.read_text(encoding="utf-8"))):
            yield pytest.param(match.group(1), id=f"{path.name}-{k}")


def _readme_csv_header() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return next(line for line in text.splitlines() if line.startswith("t_ms,gyr_x_dps"))


@pytest.fixture
def my_csv(tmp_path, monkeypatch):
    """``my.csv`` in the README's format (ms, °/s, g, µT), from the BROAD excerpt."""
    rec = load(DATA / "broad_excerpt.hdf5")
    t_ms = np.arange(len(rec)) / rec.rate_hz * 1e3
    rows = np.column_stack([t_ms, np.degrees(rec.gyr), rec.acc / 9.80665, rec.mag])
    with open(tmp_path / "my.csv", "w", encoding="utf-8") as f:
        f.write(_readme_csv_header() + "\n")
        np.savetxt(f, rows, delimiter=",", fmt="%.10g")
    monkeypatch.chdir(tmp_path)
    return tmp_path / "my.csv"


def test_the_first_screen_command(my_csv, capsys):
    assert "ahrskit estimate my.csv --plot fig.png" in (ROOT / "README.md").read_text()
    assert main(["estimate", "my.csv", "--plot", "fig.png"]) == 0
    assert "my.csv: 2000 samples" in capsys.readouterr().err
    text = Path("my.estimate.csv").read_text().splitlines()
    header = next(line for line in text if not line.startswith("#"))
    assert header.startswith("t_s,q_w,q_x,q_y,q_z,roll_deg,pitch_deg,yaw_deg")
    assert Path("fig.png").stat().st_size > 10_000


@pytest.mark.parametrize("code", list(_snippets()))
def test_runnable_snippets(code, my_csv):
    exec(compile(code, "<doc snippet>", "exec"), {})  # our own documentation


def test_there_are_runnable_snippets():
    assert len(list(_snippets())) >= 2


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_relative_links_resolve(path):
    for target, _ in LINK.findall(path.read_text(encoding="utf-8")):
        if "://" in target or target.startswith("mailto:"):
            continue
        assert (path.parent / target).exists(), f"{path.name}: broken link {target}"


def test_the_errata_are_kept():
    paper = (ROOT / "docs" / "paper.md").read_text(encoding="utf-8")
    assert "docs/paper.md" in (ROOT / "README.md").read_text(encoding="utf-8")
    for where in ("| eq. 3 |", "| eq. 4 |", "| eq. 8 |", "| eq. 13 |", "| eq. 14 |", "| Table 5 |"):
        assert where in paper
