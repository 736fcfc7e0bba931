"""The web viewer, seen in a real browser (issue 6 acceptance).

`pipeline monitor --serve` on a simulated run; once the first stations are surveyed, Debian's
chromium (headless, software WebGL, driven by playwright-core from ``tests/browser``) opens
the printed URL. The test asserts that the viewer connected and drew the panels, from the
pixels of each panel of the blueprint's layout (the viewer is one canvas): data colours (the
survey markers, the live series, the well path) in every plot and in the 3D view, text in the
status and events panels, and likewise on the drift-tracking tab once clicked; not a blank,
loading or welcome page. The screenshots are kept in ``test-artifacts/``.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from tests.conftest import ROOT

BROWSER_DIR = ROOT / "tests" / "browser"
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
W, H = 1600, 1000


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _need_browser() -> None:
    """Chromium and npm, or a skip saying how to get them; in CI (``CI`` set) they are required."""
    missing = [
        n for n, ok in ((CHROMIUM, Path(CHROMIUM).exists()), ("npm", shutil.which("npm"))) if not ok
    ]
    if not missing:
        return
    why = f"the browser test needs {' and '.join(missing)}: apt-get install chromium npm"
    if os.environ.get("CI"):  # .ci/run installs them: there, a missing browser is a failure
        pytest.fail(why)
    pytest.skip(why)


def _playwright() -> None:
    """playwright-core from npm in tests/browser (installed here if it is missing)."""
    if (BROWSER_DIR / "node_modules" / "playwright-core").is_dir():
        return
    npm = shutil.which("npm")
    assert npm, "npm is needed for the browser test (Debian: apt-get install npm)"
    r = subprocess.run(
        [npm, "ci", "--no-audit", "--no-fund"],
        cwd=BROWSER_DIR,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert r.returncode == 0, r.stdout + r.stderr


@dataclass
class Browser:
    proc: subprocess.Popen[str]

    def ask(self, line: str) -> dict[str, Any]:
        assert self.proc.stdin is not None
        assert self.proc.stdout is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        answer: dict[str, Any] = json.loads(self.proc.stdout.readline())
        return answer


@pytest.fixture
def browser_for() -> Iterator[Any]:
    _need_browser()
    _playwright()
    procs: list[subprocess.Popen[str]] = []

    def open_page(url: str, prefix: Path) -> Browser:
        proc = subprocess.Popen(
            ["node", "screenshot.js", url, str(prefix)],
            cwd=BROWSER_DIR,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        procs.append(proc)
        assert proc.stdout is not None
        ready = json.loads(proc.stdout.readline())
        assert ready == {"ready": "Rerun Viewer"}, ready
        return Browser(proc)

    yield open_page
    for proc in procs:
        if proc.poll() is None and proc.stdin is not None:
            proc.stdin.write("stop\n")
            proc.stdin.close()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()


# --- what the pixels must show -------------------------------------------------------------
# The blueprint's layout on a 1600 x 1000 page: the left 2/5 holds the 3D view, the status and
# the events (rows 5:2:3), the right 3/5 a tab bar over a grid of plots, three a row. Boxes are the
# inner parts of each panel (title bars and borders left out), as fractions of the page.
TOP, BOTTOM = 0.06, 0.965  # below the viewer's top bar, above the time panel
LEFT_SPLIT = 0.40


def _box(x0: float, x1: float, y0: float, y1: float) -> tuple[int, int, int, int]:
    return int(x0 * W), int(x1 * W), int(y0 * H), int(y1 * H)


def left_panels() -> dict[str, tuple[int, int, int, int]]:
    h = BOTTOM - TOP
    return {
        "3D": _box(0.02, LEFT_SPLIT - 0.02, TOP + 0.03, TOP + 0.48 * h),
        "status": _box(0.0, LEFT_SPLIT - 0.02, TOP + 0.55 * h, TOP + 0.68 * h),
        "events": _box(0.0, LEFT_SPLIT - 0.02, TOP + 0.75 * h, TOP + 0.98 * h),
    }


def grid_panels(names: list[str]) -> dict[str, tuple[int, int, int, int]]:
    top = TOP + 0.05  # the tab bar
    rows = -(-len(names) // 3)
    cw, rh = (1 - LEFT_SPLIT) / 3, (BOTTOM - top) / rows
    out = {}
    for k, name in enumerate(names):
        c, r = k % 3, k // 3
        x0, y0 = LEFT_SPLIT + c * cw, top + r * rh
        out[name] = _box(x0 + 0.03 * cw, x0 + 0.97 * cw, y0 + 0.12 * rh, y0 + 0.92 * rh)
    return out


SURVEY_PLOTS = ["inc", "azi", "toolface", "gl", "hl", "dip", "temp", "shock", "events_marks"]
DRIFT_PLOTS = ["accel_bias", "mag_bias", "accel_sf", "mag_sf", "nis"]


def colour_pixels(img: np.ndarray, box: tuple[int, int, int, int]) -> int:
    """Saturated pixels (data colours; the viewer's own chrome is grey) in a box."""
    x0, x1, y0, y1 = box
    a = img[y0:y1, x0:x1].astype(np.int32)
    return int(((a.max(axis=2) - a.min(axis=2)) > 90).sum())


def text_pixels(img: np.ndarray, box: tuple[int, int, int, int]) -> int:
    x0, x1, y0, y1 = box
    return int((img[y0:y1, x0:x1].max(axis=2) < 110).sum())


def judge(img: np.ndarray, plots: list[str]) -> dict[str, int]:
    """Per panel: how much it drew (colour pixels; text pixels for the status and events)."""
    out = {}
    panels = (
        {**left_panels(), **grid_panels(plots)} if plots is SURVEY_PLOTS else grid_panels(plots)
    )
    for name, box in panels.items():
        out[name] = (
            text_pixels(img, box) if name in ("status", "events") else colour_pixels(img, box)
        )
    return out


def test_the_web_viewer_shows_the_run_in_a_real_browser(
    tmp_path: Path, browser_for: Any, report: Callable[[str], None]
) -> None:
    grpc, web = _free_port(), _free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    monitor = subprocess.Popen(
        [
            *(sys.executable, "-m", "pipeline", "monitor", "--serve", "--speed", "10"),
            *("--stations", "6", "--station-s", "30", "--drill-s", "60", "--impact-after", "1"),
            *("--grpc-port", str(grpc), "--web-port", str(web), "--out", str(tmp_path)),
        ],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert monitor.stderr is not None
        url = None
        for line in monitor.stderr:
            if "web viewer: " in line:
                url = line.split("web viewer: ", 1)[1].strip()
            if "station 1 at" in line:
                break
        assert url == f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        t_open = time.monotonic()
        page = browser_for(url, tmp_path / "shot")
        ARTIFACTS.mkdir(exist_ok=True)
        deadline, k, seen = time.monotonic() + 120, 0, {}
        while True:
            k += 1
            shot = page.ask(f"shot surveys{k}")
            assert (shot["canvas"]["width"], shot["canvas"]["height"]) == (W, H), shot
            assert not shot["errors"], shot["errors"]
            img = np.asarray(Image.open(shot["shot"]).convert("RGB"))
            seen = judge(img, SURVEY_PLOTS)
            drawn = all(v >= (400 if n in ("status", "events") else 25) for n, v in seen.items())
            if drawn or time.monotonic() > deadline:
                break
            time.sleep(3)
        shutil.copy(shot["shot"], ARTIFACTS / "monitor-web.png")
        assert drawn, f"panels not drawn after {k} screenshots: {seen}"

        page.ask(f"click {int((LEFT_SPLIT + 0.135) * W)} {int((TOP - 0.012) * H)}")  # the tab
        time.sleep(3)
        drift = page.ask("shot drift")
        img = np.asarray(Image.open(drift["shot"]).convert("RGB"))
        shutil.copy(drift["shot"], ARTIFACTS / "monitor-web-drift.png")
        drift_seen = judge(img, DRIFT_PLOTS)
        assert all(v >= 25 for v in drift_seen.values()), drift_seen
        report(
            f"monitor --serve in chromium: every panel drawn after {k} screenshot(s), "
            f"{time.monotonic() - t_open:.0f} s after the page opened: {seen}; "
            f"drift tab {drift_seen}"
        )
    finally:
        monitor.send_signal(2)  # Ctrl-C: the served viewer stops with the monitor
        monitor.wait(timeout=60)
        if monitor.stderr is not None:
            monitor.stderr.close()
    assert monitor.returncode == 0
