"""MATLAB ``.mat``: BROAD trials (read) and estimates (written with ``scipy.io.savemat``).

An estimate file holds ``t_s`` (N, 1), ``quat`` (N, 4) in ``quat_order``, ``euler_deg``
(N, 3), ``heading_deg`` (N, 1), the struct ``diagnostics`` (one field per signal) and the
strings ``method``, ``frame``, ``params`` (JSON), ``quat_order``, ``diagnostics_layout``
(JSON). In MATLAB: ``e = load('est.mat'); plot(e.t_s, e.heading_deg)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ahrskit.io._common import LoadOptions, fail
from ahrskit.io.recording import Recording

__all__ = ["read", "read_estimate", "write_estimate"]


def read(path: Path, options: LoadOptions) -> Recording:
    """Read a BROAD trial from a ``.mat`` file."""
    from ahrskit.io.broad import read_broad_mat

    return read_broad_mat(path)


def write_estimate(path: Path, table: Any) -> None:
    """Write an :class:`~ahrskit.io.estimate_file.EstimateTable` with ``scipy.io.savemat``."""
    import scipy.io

    header = table.header()
    content = {
        "t_s": table.t_s[:, None],
        "quat": table.quat_ordered(),
        "euler_deg": table.euler_deg,
        "heading_deg": table.heading_deg[:, None],
        "diagnostics": {k: v.astype(np.uint8) if v.dtype == bool else v
                        for k, v in table.diagnostics.items()},
        "method": header["method"],
        "frame": header["frame"],
        "params": header["params"],
        "quat_order": header["quat_order"],
        "diagnostics_layout": header["diagnostics"],
    }
    scipy.io.savemat(path, content, do_compression=True, oned_as="column")


def read_estimate(path: Path) -> dict[str, Any]:
    """Arrays and strings of an estimate ``.mat`` file (as :func:`write_estimate` wrote them)."""
    import scipy.io

    try:
        mat = scipy.io.loadmat(path, simplify_cells=True)
    except Exception as exc:  # scipy raises many kinds for a damaged or empty file
        raise fail(path, f"not a readable MATLAB file ({type(exc).__name__}: {exc})") from None
    try:
        header = {k: str(mat[k]) for k in ("method", "frame", "params", "quat_order")}
        header["diagnostics"] = str(mat["diagnostics_layout"])
        arrays = {k: np.asarray(mat[k]) for k in ("t_s", "quat", "euler_deg")}
    except KeyError as exc:
        raise fail(path, f"not an ahrskit estimate file (no {exc})") from None
    diagnostics = mat.get("diagnostics") or {}
    if not isinstance(diagnostics, dict):
        diagnostics = {}
    return {"header": header, "arrays": arrays, "diagnostics": diagnostics}
