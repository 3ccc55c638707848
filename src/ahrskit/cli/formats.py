"""``ahrskit formats``: every file format ``ahrskit.io.load`` reads, and what each needs."""

from __future__ import annotations

import argparse
from typing import Any

from ahrskit.cli.common import print_listing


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
    missing = [r for r in rows if r["extra"] and not r["installed"]]
    notes = [f"{r['name']}: install with {r['install']}" for r in missing] or [
        "every format is installed (an extra: .venv/bin/pip install -e "
        "'.[ulog]', '.[ros]', '.[ardupilot]')"
    ]
    return print_listing(rows, args.json, "ahrskit formats (ahrskit.io.load; docs/formats.md)",
                         ("format", "suffixes", "writes", "needs", "what"), _cells,
                         notes=notes, width=160)  # fmt: skip


def _cells(r: dict[str, Any]) -> list[str]:
    """A format's cells: name, suffixes, writers, the extra it needs, description."""
    from rich.markup import escape

    needs = "-" if r["extra"] is None else f"extra {r['extra']} " + (
        "(installed)" if r["installed"] else "(not installed)")
    return [escape(str(r["name"])), " ".join(map(str, r["suffixes"])),
            ", ".join(map(str, r["writes"])) or "-", escape(needs),
            escape(str(r["description"]))]  # fmt: skip
