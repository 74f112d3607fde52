"""Run every benchmark, one process each: ``python benchmarks/run_all.py`` (the full studies,
about an hour on 2 cores) or ``python benchmarks/run_all.py --quick`` (each script's smoke mode,
what CI runs: a check that the scripts work, not a measurement; quick runs write their results
to a temporary folder, never over the committed ones).

``--only a,b`` runs a subset (script names without ``.py``). Exit status 1 if any script fails;
the summary names it. Results and their tables: docs/benchmarks.md.

``python benchmarks/run_all.py --gpu``: the one command to run where a GPU is lent (issue 21
item 4). It refuses, in one line and with exit status 2, where JAX sees no GPU; else it runs the
scripts that measure the engine on its default device (``GPU_SCRIPTS``: the GTM and linear
throughput with the NumPy baselines on the host's CPU in the same process, float32 against
float64, the tuner against the grid, the start-up), each writing its JSON as
``results/<script>_<card>.json`` (the card JAX names, e.g. ``nvidia-h100-80gb-hbm3``), and the
summary ``results/gpu_<card>.md`` with the card, the date and each script's exit and time.
Nothing about a GPU is claimed before that run.
"""

from __future__ import annotations

import argparse
import json
import re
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
    ("robust_tuning", "robust hafc tune vs random search and Optuna at equal wall-clock"),
    ("tune_vs_grid", "hafc tune vs the 32 x 32 grid sweep + analyze, warm commands"),
    ("cluster_scaling", "Dask sweep scaling"),
    ("cluster_faults", "10^5 combinations on local:2, two worker kills: RSS, bitwise equality"),
    ("report_load", "hafc report: page size and load time in headless Chromium"),
    ("start_time", "hafc simulate and hafc tune: first and warm starts (against --baseline)"),
)
NO_QUICK = ("gradient_cost",)
# --gpu: the scripts that run the engine on the default device, with their GPU batch sizes (up
# to the sweep's MAX_BATCH of 4096 and beyond, where the GPU's throughput flattens)
GPU_SCRIPTS = (
    ("gtm_throughput", ["--batches", "1,64,256,1024,4096,16384"]),
    ("sweep_throughput", ["--batches", "1,256,1024,4096"]),
    ("float32", []),
    ("tune_vs_grid", []),
    ("start_time", []),
)
# scripts that write results: in quick mode their --out goes to a temporary folder, so that a
# smoke run never overwrites the committed results (float32 writes none then)
WRITES = (
    "gtm_throughput",
    "device_scaling",
    "margins_speed",
    "sweep_throughput",
    "robust_tuning",
    "tune_vs_grid",
    "cluster_scaling",
    "cluster_faults",
    "report_load",
    "start_time",
)


def gpu_card(probe=None) -> str | None:
    """The first JAX device's kind where it is a GPU, else None (``probe``: the JSON
    ``{"platform", "kind"}`` of a child process that imports JAX on its default backend)."""
    if probe is None:
        p = subprocess.run([sys.executable, "-c", "import jax, json; d = jax.devices()[0]; "
                            "print(json.dumps({'platform': d.platform, 'kind': d.device_kind}))"],
                           capture_output=True, text=True, timeout=600)  # fmt: skip
        if p.returncode != 0 or not p.stdout.strip():
            return None
        probe = json.loads(p.stdout.strip().splitlines()[-1])
    if probe.get("platform") not in ("gpu", "cuda", "rocm"):
        return None
    return str(probe.get("kind") or "gpu")


def card_slug(card: str) -> str:
    """``NVIDIA H100 80GB HBM3`` -> ``nvidia-h100-80gb-hbm3`` (for file names)."""
    return re.sub(r"[^a-z0-9]+", "-", card.lower()).strip("-") or "gpu"


def gpu_commands(card: str, results: Path) -> list[tuple[str, list[str], Path]]:
    """(script, command, result file) of each ``GPU_SCRIPTS`` run for the card."""
    slug = card_slug(card)
    out = []
    for name, extra in GPU_SCRIPTS:
        path = results / f"{name}_{slug}.json"
        out.append((name, [sys.executable, str(HERE / f"{name}.py"), *extra, "--out", str(path)],
                    path))  # fmt: skip
    return out


def run_gpu(results: Path = HERE / "results") -> int:
    card = gpu_card()
    if card is None:
        print("run_all --gpu: JAX sees no GPU here (jax.devices()[0] is not one); install "
              "the CUDA wheels with pip install -e \".[cuda]\" on a GPU host",
              file=sys.stderr)  # fmt: skip
        return 2
    print(f"== GPU: {card}", flush=True)
    rows = []
    for name, cmd, path in gpu_commands(card, results):
        print(f"== {name} -> {path.name}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run(cmd).returncode
        rows.append((name, rc, time.perf_counter() - t0, path.name))
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    lines = [f"# Benchmarks on {card}", "",
             f"`python benchmarks/run_all.py --gpu`, {when}. Each script's JSON beside this"
             " file; their tables: docs/benchmarks.md.", "",
             "| benchmark | exit | wall s | result |", "|---|---|---|---|"]  # fmt: skip
    lines += [f"| {n} | {rc} | {t:.0f} | {f} |" for n, rc, t, f in rows]
    summary = results / f"gpu_{card_slug(card)}.md"
    summary.write_text("\n".join(lines) + "\n")
    print(f"wrote {summary}")
    failed = [n for n, rc, _, _ in rows if rc != 0]
    if failed:
        print(f"run_all --gpu: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="every script's smoke mode (CI)")
    ap.add_argument("--only", default="", help="comma-separated script names")
    ap.add_argument("--gpu", action="store_true", help="the GPU runs, results named by the card")
    a = ap.parse_args(argv)
    if a.gpu:
        if a.quick or a.only:
            print("run_all: --gpu runs its own set; not with --quick or --only", file=sys.stderr)
            return 2
        return run_gpu()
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
