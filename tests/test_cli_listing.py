"""cli.common.print_listing: the table (or JSON list) of `ahrskit formats` and `methods`."""

import json

from ahrskit.cli.common import print_listing

ROWS = [{"name": "a[1]", "n": 1}, {"name": "b", "n": 22}]


def _cells(row):
    from rich.markup import escape

    return [escape(str(row["name"])), f"[bold]{row['n']}[/bold]"]


def test_json_prints_the_rows_and_nothing_else(capsys):
    assert print_listing(ROWS, True, "T", ("name", "n"), _cells, notes=["x"]) == 0
    assert json.loads(capsys.readouterr().out) == ROWS


def test_table_has_title_columns_cells_and_escaped_notes(capsys):
    assert print_listing(ROWS, False, "my title", ("name", "count"), _cells,
                         notes=["install [extra]"], width=60) == 0  # fmt: skip
    lines = capsys.readouterr().out.splitlines()
    assert "my title" in lines[0]
    assert "name" in lines[2] and "count" in lines[2]
    body = "\n".join(lines)
    assert "a[1]" in body and "22" in body and "[bold]" not in body  # markup applied
    assert lines[-1] == "install [extra]"  # a note is text, not markup
    assert max(len(line) for line in lines) <= 60
