"""Recordings and file formats (``docs/formats.md``; ``ahrskit formats`` lists them).

* :func:`load` — any recording: ahrskit ``.h5``/``.csv``, BROAD ``.hdf5``/``.mat``, any
  delimited text, EuRoC, phone loggers, PX4 ULog, ROS bags, ArduPilot DataFlash; with a
  :class:`LoadReport` in ``Recording.meta["load_report"]``.
* :func:`save` — a :class:`Recording` to ``.h5``/``.hdf5``/``.csv`` (read back by ``load``).
* :func:`open_writer` — streaming recording writer (``.h5``/``.hdf5`` or ``.csv``).
* :func:`save_estimate` / :func:`load_estimate` — an :class:`ahrskit.Estimate` to and from
  ``.csv``, ``.h5`` or ``.mat``.
"""

from ahrskit.io.estimate_file import load_estimate, save_estimate
from ahrskit.io.loader import expand_paths, load
from ahrskit.io.recording import Recording
from ahrskit.io.registry import FORMATS
from ahrskit.io.report import LoadReport, SkippedRow
from ahrskit.io.writer import RecordingWriter, open_writer, save

__all__ = [
    "FORMATS",
    "LoadReport",
    "Recording",
    "RecordingWriter",
    "SkippedRow",
    "expand_paths",
    "load",
    "load_estimate",
    "open_writer",
    "save",
    "save_estimate",
]
