"""Delimited text: decoding, delimiter, header, and rows that can be trusted.

:func:`read_text_table` reads any delimited text file: UTF-8 with or without a byte-order
mark (Latin-1 accepted and reported), CRLF or LF line ends, ``,`` ``;`` tab or whitespace as
delimiter (sniffed from the header and the first rows), quoted cells, ``# key: value``
comment lines before the header (kept as metadata), and a header written as a comment line
(EuRoC's ``#timestamp [ns],w_RS_S_x [rad s^-1],...``). :func:`numeric_columns` converts the
used columns to numbers and sorts out the rows that cannot be trusted — too few or too many
fields, two rows glued together, text, NaN — each skipped with its line number and reason.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.io._common import fail
from ahrskit.io.report import SkippedRow

__all__ = [
    "TextTable", "cells_of", "cells_of_row", "decode_text", "numeric_columns", "read_text_table",
]

_DELIMITERS = (",", ";", "\t")
_NUMBER = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*$")
_DECIMAL_COMMA = re.compile(r"^\s*[-+]?\d+,\d+\s*$")


@dataclass
class TextTable:
    """A delimited text file split into metadata, header and data rows (as text)."""

    header: list[str]
    header_line: int
    rows: list[tuple[int, str]]  # (line number, text of a row of the header's width)
    meta: dict[str, Any] = field(default_factory=dict)
    delimiter: str | None = ","  # None: whitespace
    decimal_comma: bool = False
    skipped: list[SkippedRow] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def decode_text(path: Path, data: bytes) -> tuple[str, list[str]]:
    """Text of a file's bytes (UTF-8, BOM removed; Latin-1 as a reported fallback).

    Raises ``ValueError`` naming the file when the bytes are binary (NUL bytes).
    """
    if b"\x00" in data[:65536]:
        raise fail(path, "a binary file, not delimited text (holds NUL bytes)")
    try:
        return data.decode("utf-8-sig"), []
    except UnicodeDecodeError as exc:
        text = data.decode("latin-1")
        return text, [f"not UTF-8 (byte 0x{data[exc.start]:02x} at offset {exc.start}): read as "
                      "Latin-1"]


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    if '"' in line or "'" in line:
        return next(csv.reader(io.StringIO(line), delimiter=delimiter))
    return line.split(delimiter)


def _sniff(lines: Sequence[str]) -> str | None:
    """The delimiter that splits the header and the first rows into the same number (≥ 2)."""
    best, best_score = None, 0
    for delim in _DELIMITERS:
        counts = [len(_split(line, delim)) for line in lines]
        if counts[0] < 2:
            continue
        score = sum(c == counts[0] for c in counts) * 100 + counts[0]
        if score > best_score:
            best, best_score = delim, score
    if best is None and len(lines[0].split()) >= 2:
        return None  # whitespace
    if best is None:
        return ","
    return best


def _is_numeric_row(cells: list[str]) -> bool:
    filled = [c for c in cells if c.strip()]
    return bool(filled) and all(_NUMBER.match(c) or _DECIMAL_COMMA.match(c) for c in filled)


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _comment_meta(comments: list[str]) -> dict[str, Any]:
    meta: dict[str, Any] = {}
    for line in comments:
        body = line.lstrip("#").strip()
        key, sep, value = body.partition(":")
        if sep and key.strip() and " " not in key.strip():
            meta[key.strip()] = _parse_value(value.strip())
        elif body.startswith("ahrskit-recording"):
            meta["format"] = "ahrskit-recording"
    return meta


def read_text_table(path: Path, text: str) -> TextTable:
    """Split ``text`` (the decoded file) into metadata comments, header and rows.

    A ``#`` line after the header is not a comment the reader may drop: it is reported as
    a skipped row. Raises ``ValueError`` naming the file when no header row is found.
    """
    lines = text.splitlines()
    comments: list[str] = []
    start = None
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            comments.append(line)
            continue
        start = number
        break
    if start is None:
        raise fail(path, "no header row (column names) found")
    notes: list[str] = []
    header_at = _header_after_preamble(lines, start)
    if header_at > start:
        preamble = [ln.strip() for ln in lines[start - 1 : header_at - 1] if ln.strip()]
        comments += preamble
        notes.append(f"lines {start}-{header_at - 1} before the header read as a preamble "
                     f"(first: {preamble[0][:40]!r})")
        start = header_at
    sample = [ln for ln in (x.strip() for x in lines[start - 1 : start + 20]) if ln]
    delimiter = _sniff([ln for ln in sample if not ln.startswith("#")])
    first = _split(lines[start - 1].strip(), delimiter)
    header_line = start
    body_start = start + 1
    if _is_numeric_row(first):
        # no header row of its own: a header written as the last comment line (EuRoC)
        candidate = _split(comments[-1].lstrip("#").strip(), delimiter) if comments else []
        if len(candidate) != len(first) or _is_numeric_row(candidate):
            raise fail(
                path,
                f"line {start}: data without a header row; add a first line naming the "
                "columns (e.g. t_s,gyr_x_rad_s,...,acc_z_m_s2)",
            )
        comments.pop()
        header, header_line, body_start = candidate, start - 1, start
    else:
        header = first
    header = [h.strip().strip('"').strip() for h in header]
    table = TextTable(header, header_line, [], _comment_meta(comments), delimiter, notes=notes)
    _collect_rows(table, lines, body_start)
    return table


#: Lines searched for the header below a free-text preamble.
PREAMBLE_MAX = 50


def _header_after_preamble(lines: list[str], start: int) -> int:
    """The first line from ``start`` that is text followed by a numeric row of as many
    fields (the header below a logger's free-text preamble); ``start`` if there is none."""
    body = [(n, lines[n - 1].strip()) for n in range(start, min(len(lines), start + PREAMBLE_MAX))
            if lines[n - 1].strip() and not lines[n - 1].strip().startswith("#")]
    for (n, text), (_, following) in itertools.pairwise(body):
        delimiter = _sniff([text, following])
        a, b = _split(text, delimiter), _split(following, delimiter)
        if _is_numeric_row(a):
            break  # data reached: the header is above (or in a comment)
        if _is_numeric_row(b) and len(a) == len(b):
            return n
    return start


def _count_fields(line: str, delimiter: str | None) -> int:
    if delimiter is None:
        return len(line.split())
    if '"' in line or "'" in line:
        return len(_split(line, delimiter))
    return line.count(delimiter) + 1


def _collect_rows(table: TextTable, lines: list[str], body_start: int) -> None:
    """Data lines of the right width into ``table.rows``; the others into ``skipped``."""
    width = len(table.header)
    delim = table.delimiter
    trailing_ok = delim is not None and table.header[-1] != ""
    for number in range(body_start, len(lines) + 1):
        line = lines[number - 1].strip()
        if not line:
            continue
        if line.startswith("#"):
            table.skipped.append(SkippedRow(number, "starts with '#' (a comment among the data)"))
            continue
        n = _count_fields(line, delim)
        if trailing_ok and n == width + 1 and delim and line.endswith(delim):
            line, n = line[: -len(delim)].rstrip(), n - 1  # a delimiter at the end of the line
        if n != width:
            table.skipped.append(SkippedRow(number, _width_reason(n, width)))
            continue
        table.rows.append((number, line))
    if table.rows and delim in (";", "\t", None):
        first = _split(table.rows[0][1], delim)
        table.decimal_comma = any(_DECIMAL_COMMA.match(c) for c in first)
        if table.decimal_comma:
            table.notes.append("decimal comma (1,5 = 1.5)")


def cells_of_row(table: TextTable, text: str) -> list[str]:
    """The cells of one row's text."""
    return _split(text, table.delimiter)


def cells_of(table: TextTable) -> list[list[str]]:
    """The cells of every kept row."""
    return [_split(text, table.delimiter) for _, text in table.rows]


def _width_reason(n: int, width: int) -> str:
    if n in (2 * width - 1, 2 * width):
        return f"{n} fields for {width} columns: two rows glued together (a lost line end)"
    if n < width:
        return f"{n} fields for {width} columns: row cut short"
    return f"{n} fields for {width} columns: too many fields"


def numeric_columns(
    table: TextTable, indices: Sequence[int], allow_nan: Sequence[bool]
) -> tuple[NDArray[np.float64], NDArray[np.int64], list[SkippedRow]]:
    """Numbers of the columns ``indices`` (N, k), the line of each kept row, skipped rows.

    A row is skipped when a used cell is not a number, or is NaN/inf where ``allow_nan`` is
    False for that column; cells of unused columns are not looked at.
    """
    idx = list(indices)
    lines = np.array([n for n, _ in table.rows], dtype=np.int64)
    fast = _parse_used(table, idx)
    cells: list[list[str]] = []
    if fast is not None:
        values, ok = fast, np.ones(len(table.rows), dtype=bool)
    else:
        cells = [[row[i] for i in idx] for row in cells_of(table)]
        if table.decimal_comma:
            cells = [[c.replace(",", ".") for c in r] for r in cells]
        try:
            values = np.array(cells, dtype=np.float64).reshape(len(cells), len(idx))
            ok = np.ones(len(cells), dtype=bool)
        except ValueError:
            values, ok = _convert_rows(cells, len(idx))
    skipped: list[SkippedRow] = []
    for k in np.flatnonzero(~ok):
        bad = next(j for j, c in enumerate(cells[k]) if not _is_number(c))
        skipped.append(
            SkippedRow(int(lines[k]), f"column {table.header[idx[bad]]!r}: not a number "
                       f"({cells[k][bad].strip()[:40]!r})")
        )
    finite = np.isfinite(values) | np.asarray(allow_nan, dtype=bool)[None, :]
    for k in np.flatnonzero(ok & ~finite.all(axis=1)):
        bad = int(np.argmin(finite[k]))
        skipped.append(SkippedRow(int(lines[k]), f"column {table.header[idx[bad]]!r} is NaN/inf"))
    ok &= finite.all(axis=1)
    return values[ok], lines[ok], skipped


def _parse_used(table: TextTable, idx: list[int]) -> NDArray[np.float64] | None:
    """The used cells of every row in one pass of numpy's C parser (None: some cell is not
    a number, or the table needs the row-by-row path)."""
    if not table.rows or table.decimal_comma:
        return None
    blob = "\n".join(text for _, text in table.rows)
    try:
        values = np.loadtxt(io.StringIO(blob), delimiter=table.delimiter, usecols=idx,
                            ndmin=2, comments=None, quotechar='"', dtype=np.float64)
    except ValueError:
        return None
    return values if values.shape == (len(table.rows), len(idx)) else None


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _convert_rows(cells: list[list[str]], k: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    values = np.full((len(cells), k), np.nan)
    ok = np.ones(len(cells), dtype=bool)
    for r, row in enumerate(cells):
        try:
            values[r] = [float(c) for c in row]
        except ValueError:
            ok[r] = False
    return values, ok
