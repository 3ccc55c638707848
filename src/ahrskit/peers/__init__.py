"""Other open-source estimators behind ahrskit's interface, for comparison ("peers").

Each module registers methods in :mod:`ahrskit.filters` when imported (lazily, by
:func:`ahrskit.filters.get_method`) and converts the peer's units and earth frame to
ahrskit's: SI input, output ``[w, x, y, z]`` sensor-to-ENU.

* :mod:`ahrskit.peers.vqf_peer` — ``vqf``, ``vqf-6d``, ``vqf-offline``, ``vqf-offline-6d``
  (Laidig & Seel 2023, package ``vqf``);
* :mod:`ahrskit.peers.imufusion_peer` — ``imufusion`` (x-io Fusion, package ``imufusion``);
* :mod:`ahrskit.peers.ahrs_peer` — ``ahrs-ekf``, ``ahrs-madgwick``, ``ahrs-mahony``
  (package ``ahrs``).

The packages are the optional extra ``ahrskit[peers]``; without them, asking for such a
method raises ``ValueError`` saying what to install.

A magnetometer sample not to fuse reaches a peer as a NaN row (see
:mod:`ahrskit.sample_validity`); each wrapper does what its library allows with it (vqf: a
zero vector, which vqf skips; Fusion and ``ahrs``: a 6-D update for that sample).
"""

from __future__ import annotations

import importlib
from types import ModuleType

import numpy as np

__all__ = ["PEER_PACKAGES", "import_peer", "is_installed", "mag_or_none", "peer_methods"]

#: Peer module -> (PyPI package, import name). The methods each registers are listed once,
#: in :data:`ahrskit.filters.METHOD_MODULES`.
PEER_PACKAGES = {
    "ahrskit.peers.vqf_peer": ("vqf", "vqf"),
    "ahrskit.peers.imufusion_peer": ("imufusion", "imufusion"),
    "ahrskit.peers.ahrs_peer": ("ahrs", "ahrs"),
}


def peer_methods(peer_module: str) -> tuple[str, ...]:
    """The method names ``peer_module`` registers (from the one registry of names)."""
    from ahrskit.filters import METHOD_MODULES

    return tuple(name for name, module in METHOD_MODULES.items() if module == peer_module)


def import_peer(peer_module: str) -> ModuleType:
    """Import the third-party package behind ``peer_module``, or raise ``ValueError``."""
    package, import_name = PEER_PACKAGES[peer_module]
    methods = peer_methods(peer_module)
    try:
        return importlib.import_module(import_name)
    except ImportError:
        also = f" (also {', '.join(repr(m) for m in methods[1:])})" if len(methods) > 1 else ""
        raise ValueError(
            f"method {methods[0]!r}{also} needs the optional extra ahrskit[peers] "
            "(in the project folder: .venv/bin/pip install -e '.[peers]'; "
            f"or pip install {package})"
        ) from None


def mag_or_none(mag):
    """One magnetometer sample (3,), or None when it is not to be fused (NaN from the API)."""
    if mag is None or np.isnan(mag[0] + mag[1] + mag[2]):
        return None
    return mag


def is_installed(peer_module: str) -> bool:
    """Whether the package behind ``peer_module`` can be imported."""
    try:
        import_peer(peer_module)
    except ValueError:
        return False
    return True
