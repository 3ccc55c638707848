"""Regenerate docs/img/view_replay.png: ``ahrskit view`` replaying a BROAD trial.

Run (needs selenium, chromium and chromium-driver)::

    .venv/bin/python docs/img/make_view_screenshot.py \\
        ../shared/data/broad/07_undisturbed_fast_rotation_B.hdf5 --at 92

FILE defaults to tests/data/broad_excerpt.hdf5, ``--at`` (s) to the middle of the file. The
page shows FILE estimated with mekf at that time, with the reference board and the error
plot; the PNG is quantised to 256 colours to stay small.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from ahrskit.view import ViewServer, load_replay, replay_payload  # noqa: E402
from tests._browser import open_browser, wait_for  # noqa: E402

OUT = ROOT / "docs" / "img" / "view_replay.png"


def main() -> None:
    from PIL import Image

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", nargs="?", default=str(ROOT / "tests/data/broad_excerpt.hdf5"))
    parser.add_argument("--at", type=float, default=None, help="time shown, s")
    args = parser.parse_args()
    rep = load_replay(args.file, "mekf")
    payload = replay_payload(rep)
    t = np.asarray(payload["t"], dtype=float)
    at = 0.5 * (t[0] + t[-1]) if args.at is None else args.at
    k = int(np.argmin(np.abs(t - at)))
    title = f"{rep.name} — mekf vs reference"
    with tempfile.TemporaryDirectory() as profile, \
            ViewServer("replay", port=0, replay=payload, title=title) as server:
        browser = open_browser(Path(profile))
        try:
            browser.set_window_size(1100, 980)
            browser.get(server.url + "?antialias=1")  # multisampled even on SwiftShader
            wait_for(lambda: browser.execute_script("return window.ahrskitView.ready"))
            browser.execute_script(f"window.ahrskitView.seek({k})")
            time.sleep(1.0)
            browser.save_screenshot(str(OUT))
        finally:
            browser.quit()
    Image.open(OUT).convert("RGB").quantize(256).save(OUT, optimize=True)
    print(f"{OUT} ({t[k]:.2f} s, {OUT.stat().st_size // 1024} kB)")


if __name__ == "__main__":
    main()
