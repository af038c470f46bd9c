"""The report page's weight and load time, with its interactive 3D views (plotly.js inlined) against the same page
without them (figures only), in headless Chromium, offline.

    .venv/bin/python benchmarks/bench_report.py [WS]

WS is a workspace of the inspection pipeline (default: runs `pipelines/inspection.yaml` on the sample dive into
benchmarks/data/report_ws once). Both pages are rendered from that workspace by `auvpost report` (`report.view_*`
as configured; the figures-only page with `report.views: false`). Load time: navigation start to the page's load event plus
every 3D view drawn (its WebGL canvas sized), measured by the page itself (performance.now()), the median of
RUNS fresh Chromium processes with software WebGL (SwiftShader: no GPU here; a viewer's GPU is faster).
Last line: report_load_ratio_3d_vs_2d=X.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, SAMPLE  # noqa: E402

RUNS = 5
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--host-resolver-rules=MAP * ~NOTFOUND", "--window-size=1280,1000", "--timeout=30000", "--dump-dom"]
PROBE = """<script>
(function () {
  function ready() {
    const views = document.querySelectorAll('.view .js-plotly-plot');
    const drawn = [...views].every(v => [...v.querySelectorAll('canvas')].some(c => c.width > 0));
    if (document.readyState === 'complete' && drawn) {
      document.body.setAttribute('data-ready-ms', String(performance.now()));
    } else { setTimeout(ready, 20); }
  }
  window.addEventListener('load', ready);
})();
</script>"""


def auvpost(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "auvpost.cli.main", "--quiet", *args], check=True)


def load_ms(page: Path, scratch: Path) -> float:
    probed = scratch / f"probed_{page.parent.parent.name}.html"
    probed.write_text(page.read_text().replace("<head>", "<head>" + PROBE, 1))
    times = []
    for run in range(RUNS):
        proc = subprocess.run([shutil.which("chromium"), *FLAGS, f"--user-data-dir={scratch / f'profile{run}'}",
                               probed.as_uri()], capture_output=True, text=True, timeout=120)
        found = re.search(r'data-ready-ms="([0-9.]+)"', proc.stdout)
        if not found:
            raise SystemExit(f"the page did not finish drawing: {proc.stderr[-500:]}")
        times.append(float(found.group(1)))
    return float(np.median(times))


def main() -> None:
    ws = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "benchmarks" / "data" / "report_ws"
    if len(sys.argv) == 1 and not (ws / "manifold" / "report" / "report.html").exists():
        auvpost("run", str(REPO / "pipelines" / "inspection.yaml"), str(SAMPLE), "--out", str(ws))
    dive_ws = ws / "manifold" if (ws / "manifold").is_dir() else ws
    scratch = Path(tempfile.mkdtemp(prefix="bench_report_"))
    try:
        auvpost("report", str(dive_ws), "--out", str(scratch / "with_3d"))
        config = scratch / "report.yaml"
        config.write_text(json.dumps({"report": {"views": False}}))
        auvpost("report", str(dive_ws), "--out", str(scratch / "figures_only"), "--config", str(config))
        pages = {"with_3d": scratch / "with_3d" / "report" / "report.html",
                 "figures_only": scratch / "figures_only" / "report" / "report.html"}
        text = pages["with_3d"].read_text()
        plotly_js = len(max(re.findall(r"<script>(.*?)</script>", text, flags=re.S), key=len).encode())
        result = {}
        for name, page in pages.items():
            result[name] = {"bytes": page.stat().st_size, "load_ms": load_ms(page, scratch)}
            print(f"{name}: {result[name]['bytes'] / 1e6:.2f} MB, loaded and drawn in {result[name]['load_ms']:.0f} ms "
                  f"(median of {RUNS})")
        print(f"plotly.js inlined: {plotly_js / 1e6:.2f} MB")
        print(json.dumps(result))
        print(f"report_load_ratio_3d_vs_2d={result['with_3d']['load_ms'] / result['figures_only']['load_ms']:.2f}")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
