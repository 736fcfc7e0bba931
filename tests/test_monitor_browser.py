"""The web viewer, seen in a real browser (issue 6 acceptance).

`pipeline monitor --serve` on a simulated run; once the first stations are surveyed, Debian's
chromium (headless, software WebGL, driven by playwright-core from ``tests/browser``) opens
the printed URL. The test asserts that the viewer connected and drew the panels, from the
pixels of each panel of the blueprint's layout (the viewer is one canvas): data colours (the
survey markers, the live series, the well path) in every plot and in the 3D view, text in the
status and events panels, and likewise on the directional tab (the plan view and the vertical
section with the plan, the well and the bit; the distance to the plan and the DLS against MD)
and the drift-tracking tab once clicked; not a blank, loading or welcome page. The monitor runs
with a plan; the page opens once every station is surveyed. The waits follow the viewer: it is
shot again until what must be drawn is (a screenshot the loaded machine is late with is asked
for again), within a generous deadline. The screenshots are kept in ``test-artifacts/``.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import pytest
from PIL import Image

from pipeline.runtime.sinks.rerun_log import BIT, PLAN, SURVEY, TO_PLAN, WELL_LINE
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
# the events (rows 4:3:3), the right 3/5 a tab bar over a grid of plots (three a row on the
# surveys tab, two on the others). Boxes are the inner parts of each panel (title bars and
# borders left out), as fractions of the page.
TOP, BOTTOM = 0.06, 0.965  # below the viewer's top bar, above the time panel
LEFT_SPLIT = 0.40


def _box(x0: float, x1: float, y0: float, y1: float) -> tuple[int, int, int, int]:
    return int(x0 * W), int(x1 * W), int(y0 * H), int(y1 * H)


def left_panels() -> dict[str, tuple[int, int, int, int]]:
    h = BOTTOM - TOP
    return {
        "3D": _box(0.02, LEFT_SPLIT - 0.02, TOP + 0.03, TOP + 0.38 * h),
        "status": _box(0.0, LEFT_SPLIT - 0.02, TOP + 0.45 * h, TOP + 0.68 * h),
        "events": _box(0.0, LEFT_SPLIT - 0.02, TOP + 0.75 * h, TOP + 0.98 * h),
    }


def grid_panels(names: list[str], columns: int = 3) -> dict[str, tuple[int, int, int, int]]:
    top = TOP + 0.05  # the tab bar
    rows = -(-len(names) // columns)
    cw, rh = (1 - LEFT_SPLIT) / columns, (BOTTOM - top) / rows
    out = {}
    for k, name in enumerate(names):
        c, r = k % columns, k // columns
        x0, y0 = LEFT_SPLIT + c * cw, top + r * rh
        # a plot's legend is at its left top: what it draws is judged on the right 55 %
        left = 0.03 if name in VIEWS_2D else 0.45
        out[name] = _box(x0 + left * cw, x0 + 0.97 * cw, y0 + 0.12 * rh, y0 + 0.92 * rh)
    return out


SURVEY_PLOTS = ["inc", "azi", "toolface", "gl", "hl", "dip", "temp", "shock", "events_marks"]
DIRECTIONAL_PLOTS = ["plan_view", "section", "to_plan", "dls"]
DRIFT_PLOTS = ["accel_bias", "mag_bias", "accel_sf", "mag_sf", "nis"]
VIEWS_2D = ("plan_view", "section")
TABS_Y = TOP - 0.012  # the tab bar's titles, as a fraction of the page
TABS_X = {"directional": 0.512, "drift": 0.58}  # the middle of each tab's title
# what the directional tab must draw, by panel: the colours of the sink
DIRECTIONAL_COLOURS = {
    "plan_view": {"plan": PLAN, "well": WELL_LINE, "bit": BIT},
    "section": {"plan": PLAN, "well": WELL_LINE, "bit": BIT},
    "to_plan": dict(zip(("high", "right", "3D"), TO_PLAN, strict=True)),
    "dls": {"dls": SURVEY},
}


def colour_pixels(img: np.ndarray, box: tuple[int, int, int, int]) -> int:
    """Saturated pixels (data colours; the viewer's own chrome is grey) in a box."""
    x0, x1, y0, y1 = box
    a = img[y0:y1, x0:x1].astype(np.int32)
    return int(((a.max(axis=2) - a.min(axis=2)) > 90).sum())


def near_pixels(img: np.ndarray, box: tuple[int, int, int, int], rgb: tuple[int, ...]) -> int:
    """Pixels of (nearly: antialiasing) one colour in a box."""
    x0, x1, y0, y1 = box
    a = img[y0:y1, x0:x1].astype(np.int32)
    return int((np.abs(a - np.array(rgb)).max(axis=2) <= 40).sum())


def tab_active(img: np.ndarray, tab: str) -> bool:
    """Whether the viewer shows ``tab``: its title on the active tab's blue (the blue is most
    of a box around the title's middle, the title's letters the rest)."""
    x, y = int(TABS_X[tab] * W), int(TABS_Y * H)
    a = img[y - 8 : y + 8, x - 20 : x + 20].astype(np.int32)
    blue = (a[..., 2] > 180) & (a[..., 0] < 90)
    return bool(blue.mean() > 0.5)


def text_pixels(img: np.ndarray, box: tuple[int, int, int, int]) -> int:
    x0, x1, y0, y1 = box
    return int((img[y0:y1, x0:x1].max(axis=2) < 110).sum())


def judge(img: np.ndarray, plots: list[str]) -> dict[str, int]:
    """Per panel: how much it drew (colour pixels; text pixels for the status and events)."""
    out = {}
    if plots is SURVEY_PLOTS:
        panels = {**left_panels(), **grid_panels(plots)}
    else:
        panels = grid_panels(plots, columns=2)
    if plots is DIRECTIONAL_PLOTS:  # each thing in its own colour: the plan, the well, the bit
        return {
            f"{name}:{what}": near_pixels(img, panels[name], rgb)
            for name, colours in DIRECTIONAL_COLOURS.items()
            for what, rgb in colours.items()
        }
    for name, box in panels.items():
        out[name] = (
            text_pixels(img, box) if name in ("status", "events") else colour_pixels(img, box)
        )
    return out


def drawn(seen: dict[str, int]) -> bool:
    """Text in the status and events, data in every plot (a few pixels of each colour that
    must be there in the directional tab: the bit is one point)."""
    return all(
        v >= (400 if n in ("status", "events") else 8 if ":" in n else 25) for n, v in seen.items()
    )


# A plan near the simulated well (6 stations from 500 m, 2 -> 60 deg, azi 40 -> 70), a little
# steeper, and on ahead of it
PLAN_CSV = "md_m,inc_deg,azi_deg\n0,0,40\n500,4,40\n650,62,70\n800,62,70\n"
SHOT_MS = 60_000  # one screenshot's wait: a late one (a loaded machine) is asked for again
DEADLINE_S = 600.0  # the whole wait for a tab's panels to be drawn


@dataclass
class Progress:
    """What the monitor says on stderr, read as it comes (an unread pipe would stall it)."""

    lines: list[str]
    surveyed: threading.Event

    @classmethod
    def follow(cls, stream: IO[str], stations: int) -> Progress:
        p = cls([], threading.Event())

        def read() -> None:
            for line in stream:
                p.lines.append(line)
                if f"station {stations - 1} at" in line:
                    p.surveyed.set()
            p.surveyed.set()  # the monitor ended: nothing more to wait for

        threading.Thread(target=read, daemon=True).start()
        return p

    def url(self) -> str | None:
        for line in self.lines:
            if "web viewer: " in line:
                return line.split("web viewer: ", 1)[1].strip()
        return None


def shoot_until_drawn(page: Browser, tab: str, plots: list[str]) -> tuple[Any, dict[str, int], str]:
    """Screenshots of the page until it shows ``tab`` (clicked again while it does not: a busy
    viewer can miss a click) with every panel of ``plots`` showing what it must (the viewer's
    progress, not a fixed wait), or ``DEADLINE_S`` passes; the last one, what it showed, and
    how it went (screenshots, late ones, clicks, seconds)."""
    t0 = time.monotonic()
    k = late = clicks = 0
    seen: dict[str, int] = {}
    while True:
        k += 1
        shot = page.ask(f"shot {tab}{k} {SHOT_MS}")
        assert not shot["errors"], shot["errors"]
        if "late" in shot:
            late += 1
        else:
            assert (shot["canvas"]["width"], shot["canvas"]["height"]) == (W, H), shot
            img = np.asarray(Image.open(shot["shot"]).convert("RGB"))
            if tab in TABS_X and not tab_active(img, tab):
                clicks += 1
                page.ask(f"click {int(TABS_X[tab] * W)} {int(TABS_Y * H)}")
                seen = {}
            else:
                seen = judge(img, plots)
                if drawn(seen):
                    break
        assert time.monotonic() - t0 < DEADLINE_S, (
            f"{tab}: panels not drawn after {k} screenshots ({late} late, {clicks} clicks): {seen}"
        )
        time.sleep(2)
    how = f"{k} screenshot(s), {late} late, {clicks} click(s), {time.monotonic() - t0:.0f} s"
    return shot, seen, how


def test_the_web_viewer_shows_the_run_in_a_real_browser(
    tmp_path: Path, browser_for: Any, report: Callable[[str], None]
) -> None:
    grpc, web = _free_port(), _free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    plan = tmp_path / "plan.csv"
    plan.write_text(PLAN_CSV)
    stations = 6
    monitor = subprocess.Popen(
        [
            *(sys.executable, "-m", "pipeline", "monitor", "--serve", "--speed", "10"),
            *("--stations", str(stations), "--station-s", "30", "--drill-s", "60"),
            *("--impact-after", "1", "--plan", str(plan)),
            *("--grpc-port", str(grpc), "--web-port", str(web), "--out", str(tmp_path)),
        ],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert monitor.stderr is not None
        progress = Progress.follow(monitor.stderr, stations)
        # the whole run in the viewer: every survey against MD, the plan, the path to the bit
        assert progress.surveyed.wait(DEADLINE_S), "".join(progress.lines)
        url = progress.url()
        assert url == f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        t_open = time.monotonic()
        page = browser_for(url, tmp_path / "shot")
        ARTIFACTS.mkdir(exist_ok=True)
        shots = {}
        for tab, plots, artifact in (
            ("surveys", SURVEY_PLOTS, "monitor-web.png"),
            ("directional", DIRECTIONAL_PLOTS, "monitor-web-directional.png"),
            ("drift", DRIFT_PLOTS, "monitor-web-drift.png"),
        ):
            shot, seen, how = shoot_until_drawn(page, tab, plots)
            shutil.copy(shot["shot"], ARTIFACTS / artifact)
            shots[tab] = f"{how}: {seen}"
        report(
            f"monitor --serve --plan in chromium, {time.monotonic() - t_open:.0f} s after the "
            f"page opened: " + "; ".join(f"{tab} tab {v}" for tab, v in shots.items())
        )
    finally:
        monitor.send_signal(2)  # Ctrl-C: the served viewer stops with the monitor
        monitor.wait(timeout=60)
        if monitor.stderr is not None:
            monitor.stderr.close()
    assert monitor.returncode == 0
