"""``ahrskit formats``: every file format ``ahrskit.io.load`` reads, and what each needs."""

from __future__ import annotations

import argparse
import json
from typing import Any


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``formats``."""
    p = subparsers.add_parser("formats", help="list the file formats that can be read")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    p.set_defaults(func=run)
    return p


def format_table() -> list[dict[str, Any]]:
    """One row per format: name, suffixes, read/write roles, extra, whether it is installed."""
    from ahrskit.io.registry import FOLDER, FORMATS

    return [
        {
            "name": f.name,
            "suffixes": [("folder" if s == FOLDER else s) for s in f.suffixes],
            "reads": "recording_reader" in f.roles,
            "writes": [r.split("_")[0] for r in f.roles if r.endswith("_writer")],
            "description": f.description,
            "extra": f.extra,
            "installed": f.available(),
            "install": f.install_hint(),
        }
        for f in FORMATS
    ]


def run(args) -> int:
    """Run ``ahrskit formats``."""
    rows = format_table()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title="ahrskit formats (ahrskit.io.load; docs/formats.md)")
    for col in ("format", "suffixes", "writes", "needs", "what"):
        table.add_column(col)
    for r in rows:
        needs = "-" if r["extra"] is None else f"extra {r['extra']} " + (
            "(installed)" if r["installed"] else "(not installed)")
        table.add_row(escape(str(r["name"])), " ".join(map(str, r["suffixes"])),
                      ", ".join(map(str, r["writes"])) or "-", escape(needs),
                      escape(str(r["description"])))
    console = Console(width=160)
    console.print(table)
    missing = [r for r in rows if r["extra"] and not r["installed"]]
    for r in missing:
        console.print(escape(f"{r['name']}: install with {r['install']}"))
    if not missing:
        console.print(escape("every format is installed (an extra: .venv/bin/pip install -e "
                             "'.[ulog]', '.[ros]', '.[ardupilot]')"))
    return 0
