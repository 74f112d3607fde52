"""Run every benchmark, one process each: ``python benchmarks/run_all.py`` (the full studies,
about an hour on 2 cores) or ``python benchmarks/run_all.py --quick`` (each script's smoke mode,
what CI runs: a check that the scripts work, not a measurement; quick runs write their results
to a temporary folder, never over the committed ones).

``--only a,b`` runs a subset (script names without ``.py``). Exit status 1 if any script fails;
the summary names it. Results and their tables: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

# (script, what it measures); step_profile needs the optional profiler converter (xprof) and is
# run by hand; gradient_cost has no quick mode (its full run only, skipped by --quick)
SCRIPTS = (
    ("gtm_throughput", "GTM hybrid RLS: engine vs NumPy ports, flatness, flops vs GEMM peak"),
    ("device_scaling", "1 vs 2 devices, bitwise equality"),
    ("margins_speed", "batched margins vs python-control"),
    ("float32", "float32 vs float64: throughput and metric error"),
    ("sweep_throughput", "linear plant: engine vs NumPy ports; sweep memory"),
    ("gradient_cost", "gradient cost over forward cost, memory per point"),
    ("tuning_study", "hafc tune vs a brute-force grid"),
    ("robust_tuning", "robust hafc tune vs random search and Optuna at equal wall-clock"),
    ("tune_vs_grid", "hafc tune vs the 32 x 32 grid sweep + analyze, warm commands"),
    ("cluster_scaling", "Dask sweep scaling"),
    ("cluster_faults", "10^5 combinations on local:2, two worker kills: RSS, bitwise equality"),
    ("report_load", "hafc report: page size and load time in headless Chromium"),
    ("start_time", "hafc simulate and hafc tune: first and warm starts (against --baseline)"),
)
NO_QUICK = ("gradient_cost",)
# scripts that write results: in quick mode their --out goes to a temporary folder, so that a
# smoke run never overwrites the committed results (float32 writes none then)
WRITES = ("gtm_throughput", "device_scaling", "margins_speed", "sweep_throughput", "tuning_study",
          "robust_tuning", "tune_vs_grid", "cluster_scaling", "cluster_faults",
          "report_load", "start_time")  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="every script's smoke mode (CI)")
    ap.add_argument("--only", default="", help="comma-separated script names")
    a = ap.parse_args(argv)
    chosen = [s for s in SCRIPTS if not a.only or s[0] in a.only.split(",")]
    if a.quick:
        chosen = [s for s in chosen if s[0] not in NO_QUICK]
    unknown = set(filter(None, a.only.split(","))) - {s[0] for s in SCRIPTS}
    if unknown:
        print(f"run_all: unknown benchmark(s): {', '.join(sorted(unknown))}", file=sys.stderr)
        return 2
    summary = []
    scratch = tempfile.mkdtemp(prefix="hafc_bench_quick_")
    for name, what in chosen:
        cmd = [sys.executable, str(HERE / f"{name}.py")] + (["--quick"] if a.quick else [])
        if a.quick and name in WRITES:
            cmd += ["--out", str(Path(scratch) / f"{name}.json")]
        print(f"== {name}: {what}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run(cmd).returncode
        summary.append((name, rc, time.perf_counter() - t0))
    print("\n| benchmark | exit | wall s |\n|---|---|---|")
    for name, rc, t in summary:
        print(f"| {name} | {rc} | {t:.0f} |")
    failed = [name for name, rc, _ in summary if rc != 0]
    if failed:
        print(f"run_all: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
