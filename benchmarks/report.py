"""report.html of HOMA Table 1: how long `homa view` takes to write it, its size, and how long headless
Chromium (software WebGL, as on a machine without a GPU) takes until every plot is drawn.

Run: python benchmarks/report.py [--plan out/rendezvous/plan.json] [--screenshot docs/report_table1.png]
Without --plan it first runs `homa rendezvous` (the default Table 1 job) into a temporary folder.
"""
from __future__ import annotations

import _common  # noqa: F401  (takes benchmarks/ off sys.path)

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def chromium_ready_ms(report: Path, shot: Path, fragment: str = "t=0.35") -> tuple[float, float, str]:
    """(the page's own time to ready in ms, the browser run's wall time in s, the page status)."""
    t = time.perf_counter()
    out = subprocess.run(["chromium", "--headless", "--no-sandbox", "--enable-unsafe-swiftshader",
                          "--use-angle=swiftshader", "--hide-scrollbars", "--window-size=1600,1400",
                          "--virtual-time-budget=8000", f"--screenshot={shot}", "--dump-dom",
                          f"{report.resolve().as_uri()}#{fragment}"], capture_output=True, text=True)
    wall = time.perf_counter() - t
    body = re.search(r"<body[^>]*>", out.stdout).group(0)
    ready = re.search(r'data-ready-ms="(\d+)"', body)
    status = re.search(r'data-status="([^"]*)"', body).group(1)
    return (float(ready.group(1)) if ready else float("nan")), wall, status


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--plan", type=Path, help="a plan.json (default: run homa rendezvous first)")
    p.add_argument("--screenshot", type=Path, help="keep the screenshot here (e.g. docs/report_table1.png)")
    args = p.parse_args()
    work = Path(tempfile.mkdtemp())
    if args.plan is None:
        subprocess.run(["homa", "rendezvous", "--out", str(work), "--quiet", "--no-figures"], check=True,
                       stdout=subprocess.DEVNULL)
        plan = work / "plan.json"
    else:
        plan = args.plan
    folder = work / "view"
    folder.mkdir(exist_ok=True)
    shutil.copy(plan, folder / "plan.json")
    t = time.perf_counter()
    subprocess.run(["homa", "view", str(folder)], check=True, stdout=subprocess.DEVNULL)
    view_s = time.perf_counter() - t
    report = folder / "report.html"
    shot = args.screenshot or work / "report.png"
    ready = [chromium_ready_ms(report, shot) for _ in range(3)]
    print(f"machine: {_common.cpu_model()}, {_common.os.cpu_count()} cores; chromium "
          f"{subprocess.run(['chromium', '--version'], capture_output=True, text=True).stdout.strip()}")
    print("| what | value |\n|---|---:|")
    print(f"| `homa view` wall (plan flown again, page written; a fresh process, compilation included) | {view_s:.1f} s |")
    print(f"| report.html size | {report.stat().st_size / 1e6:.2f} MB |")
    print(f"| page ready in headless Chromium, software WebGL (best / worst of 3) | "
          f"{min(r[0] for r in ready) / 1e3:.2f} / {max(r[0] for r in ready) / 1e3:.2f} s |")
    print(f"| browser run wall, start to screenshot (best of 3) | {min(r[1] for r in ready):.1f} s |")
    print(f"| page status | {ready[-1][2]} |")
    if args.screenshot:
        from PIL import Image

        im = Image.open(shot)
        im.resize((1200, round(im.height * 1200 / im.width)), Image.LANCZOS).save(shot, optimize=True)
        print(f"screenshot: {shot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
