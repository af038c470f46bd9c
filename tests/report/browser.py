"""Headless Chromium, offline, on a copy of a report page with a probe script added: the page's errors, its
scroll width and the boxes of its 3D views' canvases, then a screenshot of the whole page."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

# no network at all: every host name resolves to nothing, so a fetch would fail and be logged
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--disable-quic",
         "--host-resolver-rules=MAP * ~NOTFOUND", "--hide-scrollbars", "--enable-logging=stderr", "--v=0"]
SETTLE_MS = 4000  # after load, for plotly to draw every view

PROBE = """<script>
window.__errors = [];
const __error = console.error;
console.error = (...a) => { window.__errors.push(a.map(String).join(' ')); __error(...a); };
window.addEventListener('error', e => window.__errors.push('uncaught: ' + (e.message || e.target.src || e.type)), true);
window.addEventListener('unhandledrejection', e => window.__errors.push('rejection: ' + e.reason));
window.addEventListener('load', () => setTimeout(() => {
  const box = el => { const r = el.getBoundingClientRect(); return [r.left + scrollX, r.top + scrollY, r.width, r.height]; };
  const probe = {errors: window.__errors, scrollWidth: document.documentElement.scrollWidth,
                 clientWidth: document.documentElement.clientWidth, height: document.documentElement.scrollHeight,
                 views: [...document.querySelectorAll('.view .js-plotly-plot')].map(box),
                 canvases: [...document.querySelectorAll('.view canvas')].map(box)};
  document.body.setAttribute('data-probe', JSON.stringify(probe));
}, %d));
</script>""" % SETTLE_MS


@dataclass
class PageCheck:
    errors: list[str]  # console errors, uncaught exceptions, failed loads
    scroll_width: int
    client_width: int
    views: list[list[float]]  # x, y, w, h of each 3D view (page px)
    canvases: list[list[float]]
    screenshot: np.ndarray | None  # the whole page, BGR


def _chromium(args: list[str], profile: Path) -> subprocess.CompletedProcess:
    binary = shutil.which("chromium")
    assert binary, "chromium is installed by the set-up (make test)"
    return subprocess.run([binary, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True, text=True,
                          timeout=180)


def _log_errors(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "Uncaught" in line or "Failed to load" in line
            or "ERR_NAME_NOT_RESOLVED" in line]


def check_page(page: Path, tmp_path: Path, width: int) -> PageCheck:
    """Open a copy of the page (probe added) at the window width: errors and layout from the DOM, then a
    screenshot of the whole page height."""
    probed = tmp_path / f"probed_{width}.html"
    probed.write_text(page.read_text().replace("<head>", "<head>" + PROBE, 1))
    budget = f"--virtual-time-budget={SETTLE_MS + 6000}"
    dom = _chromium([budget, f"--window-size={width},1000", "--dump-dom", probed.as_uri()], tmp_path / "profile")
    found = re.search(r'data-probe="([^"]*)"', dom.stdout)
    assert found, dom.stderr[-2000:]
    probe = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    shot = tmp_path / f"shot_{width}.png"
    height = int(min(probe["height"], 16000))
    run = _chromium([budget, f"--window-size={width},{height}", f"--screenshot={shot}", probed.as_uri()],
                    tmp_path / "profile")
    return PageCheck(errors=probe["errors"] + _log_errors(dom.stderr) + _log_errors(run.stderr),
                     scroll_width=probe["scrollWidth"], client_width=probe["clientWidth"], views=probe["views"],
                     canvases=probe["canvases"], screenshot=cv2.imread(str(shot)))


def region_std(img: np.ndarray, box: list[float]) -> float:
    """Grey-level σ over a page region (x, y, w, h): 0 for a blank canvas."""
    x, y, w, h = (int(round(v)) for v in box)
    crop = img[max(y, 0):y + h, max(x, 0):x + w]
    return float(cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY).std()) if crop.size else 0.0


def static_html(text: str) -> str:
    """The page without its scripts' bodies (plotly.js names URLs in its code that it never fetches here)."""
    return re.sub(r"<script[^>]*>.*?</script>", "<script></script>", text, flags=re.S)
