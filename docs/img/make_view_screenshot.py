"""Regenerate docs/img/view_replay.png: ``ahrskit view`` replaying the BROAD excerpt.

Run ``.venv/bin/python docs/img/make_view_screenshot.py`` (needs selenium, chromium and
chromium-driver). The page shows tests/data/broad_excerpt.hdf5 estimated with mekf, at the
first sample at -20° of roll, with the reference board and the error plot; the PNG is
quantised to 256 colours to stay small.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from ahrskit import quaternion  # noqa: E402
from ahrskit.view import ViewServer, load_replay, replay_payload  # noqa: E402
from tests._browser import open_browser, wait_for  # noqa: E402

#: Roll of the pose shown, degrees (the trial ends rolling to -85°).
ROLL_DEG = -20.0
OUT = ROOT / "docs" / "img" / "view_replay.png"


def main() -> None:
    from PIL import Image

    rep = load_replay(ROOT / "tests" / "data" / "broad_excerpt.hdf5", "mekf")
    roll_deg = np.degrees(quaternion.to_euler(rep.quat)[:, 0])
    k = int(np.argmin(np.abs(roll_deg - ROLL_DEG)))  # the board clearly tilted
    with tempfile.TemporaryDirectory() as profile, \
            ViewServer("replay", port=0, replay=replay_payload(rep),
                       title="BROAD excerpt — mekf vs reference") as server:
        browser = open_browser(Path(profile))
        try:
            browser.set_window_size(1100, 980)
            browser.get(server.url)
            wait_for(lambda: browser.execute_script("return window.ahrskitView.ready"))
            browser.execute_script(f"window.ahrskitView.seek({k})")
            time.sleep(1.0)
            browser.save_screenshot(str(OUT))
        finally:
            browser.quit()
    Image.open(OUT).convert("RGB").quantize(256).save(OUT, optimize=True)
    print(f"{OUT} (sample {k}, {OUT.stat().st_size // 1024} kB)")


if __name__ == "__main__":
    main()
