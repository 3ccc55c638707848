"""One entry point for every recording format: :func:`load` looks the format up by suffix."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ahrskit.io._common import LoadOptions, fail
from ahrskit.io.recording import Recording
from ahrskit.io.registry import folder_format, format_module, readable_suffixes

__all__ = ["RECORDING_SUFFIXES", "TRIAL_SUFFIXES", "expand_paths", "load"]

#: Suffixes :func:`load` reads.
RECORDING_SUFFIXES = readable_suffixes()
#: Suffixes collected from a folder by :func:`expand_paths` (free-form text suffixes left out).
TRIAL_SUFFIXES = tuple(s for s in RECORDING_SUFFIXES if s not in (".txt", ".dat", ".tsv"))


def load(
    path: str | Path, *, columns: Mapping[str, str] | None = None, strict: bool = False
) -> Recording:
    """Read a recording into a :class:`Recording` (SI units, ahrskit's sensor frame).

    Parameters
    ----------
    path : str or Path
        A file or a recording folder; the format comes from the suffix (``ahrskit formats``
        and ``docs/formats.md`` list them): ``.h5``/``.hdf5`` (ahrskit, BROAD), ``.mat``
        (BROAD), ``.csv``/``.tsv``/``.txt`` (any delimited text: ahrskit's CSV, x-io,
        Arduino loggers, EuRoC, phyphox), ``.zip`` or a folder (Sensor Logger, phyphox),
        ``.ulg`` (PX4), ``.bag``/``.db3``/``.mcap`` or a bag folder (ROS), ``.bin``
        (ArduPilot).
    columns : mapping, optional
        ahrskit column name → the file's header, for text columns not recognised by name
        (the name carries the unit: ``{"acc_x_g": "AccX", ..., "t_ms": "Computer time"}``).
    strict : bool
        Make any skipped row (broken, text, time out of order) an error naming the first.

    Returns
    -------
    Recording
        With ``meta["load_report"]`` (:class:`~ahrskit.io.report.LoadReport`): what was
        read, assumed, ignored and skipped.

    Raises
    ------
    ValueError
        Naming the file and what is wrong, for any file that cannot be read.
    """
    path = Path(path)
    module = format_module(path, "recording_reader")
    if not path.exists():
        raise fail(path, "no such file")
    if columns and not getattr(module, "ACCEPTS_COLUMNS", False):
        raise fail(path, "columns= (--map) applies to delimited text files; this format names "
                   "its fields itself")
    options = LoadOptions(columns=dict(columns) if columns else None, strict=strict)
    try:
        return module.read(path, options)
    except ValueError as exc:
        if str(path) in str(exc):
            raise
        raise fail(path, str(exc)) from None
    except (OSError, KeyError, IndexError, TypeError, UnicodeError, EOFError) as exc:
        raise fail(path, f"cannot be read ({type(exc).__name__}: {exc})") from None


def expand_paths(paths: list[str | Path], suffixes: tuple[str, ...] = TRIAL_SUFFIXES) -> list[Path]:
    """Files as given, folders replaced by the recordings they hold (sorted by name).

    A folder that is itself one recording (a phone export, a ROS 2 bag) stays as it is;
    otherwise its files with ``suffixes`` and its sub-folders that are recordings are
    collected. Raises ``ValueError`` for a path that does not exist or a folder without any.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            if folder_format(p) is not None:
                out.append(p)
                continue
            found = sorted(
                f for f in p.iterdir()
                if (f.is_file() and f.suffix.lower() in suffixes)
                or (f.is_dir() and folder_format(f) is not None)
            )
            if not found:
                raise fail(p, f"folder holds no {'/'.join(suffixes)} files")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise fail(p, "no such file or folder")
    return out
