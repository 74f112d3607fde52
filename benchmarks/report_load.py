"""`hafc report` of a sweep file: the page's size and its load time in headless Chromium.

    python benchmarks/report_load.py               # the main job's map (out/default_sweep.h5)
    python benchmarks/report_load.py --file OUT.h5
    python benchmarks/report_load.py --quick       # a 2 x 2 linear-plant sweep (CI smoke)

Goals (issue 22): at most 5 MB for the main job's map, at most 2 s to load. Load time: from
`page.goto` of the file to the map's cells drawn by the page's own script (the map's data
source filled), in a fresh page each time, median and worst of ``--repeats``; Debian's Chromium,
headless, driven by Playwright (the flags of tests/test_explore_report.py). Writes a JSON result
with the machine's load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_explore_report import ARGS, CHROMIUM, READY  # noqa: E402

QUICK_CONFIG = 'plant = "linear"\ndt = 0.01\nduration_s = 2.5\nsave_every = 5\ndirect = true\n'
QUICK_SPEC = 'name = "quick"\nbase = "lin.toml"\n[grid]\ngamma = [0.0, 100.0]\nmu = [0.0, 0.5]\n'


def _quick_file(d: Path) -> Path:
    (d / "lin.toml").write_text(QUICK_CONFIG)
    (d / "spec.toml").write_text(QUICK_SPEC)
    out = d / "quick.h5"
    hafc = [sys.executable, "-m", "hafc_jax.cli.main"]
    for cmd in (["sweep", str(d / "spec.toml"), "-o", str(out), "--no-progress"],
                ["analyze", str(out)]):  # fmt: skip
        subprocess.run([*hafc, *cmd], check=True, stdout=subprocess.DEVNULL)
    return out


def measure(src: Path, html: Path, repeats: int) -> dict:
    from playwright.sync_api import sync_playwright

    from hafc_jax.explore.report import write_report

    t0 = time.perf_counter()
    write_report(src, html)
    write_s = time.perf_counter() - t0
    loads = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        for _ in range(repeats):
            page = browser.new_page(viewport={"width": 1300, "height": 1400})
            errors = []
            page.on("pageerror", lambda e, errors=errors: errors.append(str(e)))
            t0 = time.perf_counter()
            page.goto(html.as_uri())
            page.wait_for_function(READY, timeout=60_000)
            loads.append(time.perf_counter() - t0)
            if errors:
                raise SystemExit(f"report_load: the page raised {errors[0]}")
            page.close()
        browser.close()
    return {
        "file": str(src),
        "report_bytes": html.stat().st_size,
        "report_mb": round(html.stat().st_size / 1e6, 3),
        "write_s": round(write_s, 3),
        "load_s_median": round(statistics.median(loads), 3),
        "load_s_max": round(max(loads), 3),
        "load_s_all": [round(x, 3) for x in loads],
        "goal": {"report_mb_max": 5.0, "load_s_max": 2.0},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default=str(ROOT / "out" / "default_sweep.h5"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="a 2 x 2 linear sweep, 2 loads")
    ap.add_argument("--out", default=None, help="result JSON (default benchmarks/results/)")
    a = ap.parse_args(argv)
    scratch = Path(tempfile.mkdtemp(prefix="hafc_report_load_"))
    src = _quick_file(scratch) if a.quick else Path(a.file)
    if not src.is_file():
        print(f"report_load: {src} not found (run `hafc sweep` first, or --file)", file=sys.stderr)
        return 2
    load_before = os.getloadavg()
    res = measure(src, scratch / "report.html", 2 if a.quick else a.repeats)
    res.update(
        load_average_before=[round(x, 2) for x in load_before],
        load_average_after=[round(x, 2) for x in os.getloadavg()],
        machine=platform.node(),
        chromium=CHROMIUM,
        utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    )
    out = Path(a.out) if a.out else HERE / "results" / "report_load_vm.json"
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
