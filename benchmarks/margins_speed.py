"""Batched margins: ``hafc_jax.analysis.margins`` against a python-control loop.

Run by hand (not a test)::

    python benchmarks/margins_speed.py            # a few minutes on 2 busy cores
    python benchmarks/margins_speed.py --quick    # under 30 s (CI smoke-runs it): B = 256,
                                                  # 60 python-control systems, no "eig" row

In one process, for each set of loops and batch size:

1. ``margins(num, den)`` (the default ``method="auto"``: eigensolver-free fast path, companion
   eigenvalues for the systems it flags): the first call (compile, if the size's power-of-two
   bucket is new) timed on its own, then the median of ``--repeats`` calls, each ended by
   ``block_until_ready``. The same for ``method="eig"`` (companion eigenvalues for every
   system: the method before issue 10), for the record.
2. python-control: ``control.stability_margins(sys)`` in a Python loop over ``--reference``
   systems of the same batch, the transfer functions built beforehand (not timed: the
   conservative baseline), in ``--repeats`` chunks, each timed right after one of the
   ``margins`` repeats of 1. (interleaved, so a change of load on the shared machine hits both
   sides); loops/s is the median over the chunks.
3. Agreement on those systems: gain and phase margins and their frequencies from that call, the
   delay margin and its frequency from ``returnall`` (MATLAB allmargin's convention, as
   tests/test_analysis_margins.py); the maximum relative difference over finite margins, and the
   count of infinite/nan patterns that differ. Exit status 1 if it exceeds 1e-6.
4. Recompilation: the compiled function's trace count before and after a call with a batch
   size that is not a power of two (same bucket): it must not grow.

Sets: ``paper`` (the learning-rate loops of the three laws, ``loop_learning_rate``, and the
plant-input loop ``loop_plant_input``, gains and learning rates drawn log-uniformly over the
ranges of the paper's sweeps; degree 3), ``random3`` and ``random6`` (random stable and unstable
systems of degree <= 3 and <= 6, as tests/test_analysis_margins.py draws them).

Prints a table and writes JSON to benchmarks/results/margins_speed.json (machine load from
``os.getloadavg()`` before and after, versions). Timings on a shared machine are noisy: the
ratio is of two medians taken minutes apart in one process.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import control  # noqa: E402
import jax  # noqa: E402

import hafc_jax  # noqa: E402
from hafc_jax.analysis import loop_learning_rate, loop_plant_input  # noqa: E402
from hafc_jax.analysis.transition import law_coupling  # noqa: E402

hafc_jax.enable_x64()
M = importlib.import_module("hafc_jax.analysis.margins")
FIELDS = ("gain_margin", "phase_margin_deg", "delay_margin_s", "phase_crossover_freq",
          "gain_crossover_freq", "delay_margin_freq")  # fmt: skip
TOLERANCE = 1e-6


def paper_loops(n, seed):
    """``n`` loops (a quarter per law's learning-rate loop, a quarter at the plant input)."""
    rng = np.random.default_rng(seed)
    kp = rng.uniform(0.5, 12.0, n)
    ki = rng.uniform(0.2, 36.0, n)
    learn = dict(
        gamma=10 ** rng.uniform(-1, 5, n), mu=rng.choice([0.0, 1.0, 10.0], n),
        lam=10 ** rng.uniform(-1, 5, n), r=10 ** rng.uniform(-1, 3, n),
        alpha0=10 ** rng.uniform(-2, 0, n), alpha1=10 ** rng.uniform(-1, 1, n),
        gamma_pe=10 ** rng.uniform(-2, 0, n),
    )  # fmt: skip
    parts = np.array_split(np.arange(n), 4)
    nums, dens = np.zeros((n, 4)), np.zeros((n, 4))
    for law, idx in zip(("direct", "indirect", "hybrid_rls"), parts, strict=False):
        sub = {k: v[idx] for k, v in learn.items()}
        num, den = loop_learning_rate(law, kp[idx], ki[idx], **sub)
        nums[idx], dens[idx] = np.asarray(num), np.asarray(den)
    idx = parts[3]
    sub = {k: v[idx] for k, v in learn.items()}
    g, c = law_coupling("hybrid_rls", **{k: sub[k] for k in ("gamma", "alpha0", "r", "alpha1")})
    num, den = loop_plant_input(kp[idx], ki[idx], g, c)
    nums[idx], dens[idx] = np.asarray(num), np.asarray(den)
    return nums, dens


def random_systems(n, degree, seed):
    """Random loops of degree <= ``degree`` (tests/test_analysis_margins.py's generator)."""
    rng = np.random.default_rng(seed)
    nums, dens = np.zeros((n, degree + 1)), np.zeros((n, degree + 1))
    for i in range(n):
        nd = rng.integers(1, degree + 1)
        nn = rng.integers(0, nd + 1)
        poles = rng.normal(size=nd) * rng.choice([0.3, 1.0, 3.0])
        if i % 2 == 0:
            poles = -np.abs(poles) - 0.05
        den = np.real(np.poly(poles)) if i % 4 < 2 else np.r_[1.0, 2 * rng.normal(size=nd)]
        nums[i, degree - nn :] = rng.normal(size=nn + 1) * 10 ** rng.uniform(-1, 2)
        dens[i, degree - nd :] = den
    return nums, dens


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def _tfs(nums, dens):
    pairs = zip(nums, dens, strict=True)
    return [control.tf(np.trim_zeros(a, "f"), np.trim_zeros(b, "f")) for a, b in pairs]


def _reference(tfs):
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for sys_ in tfs:
            gm, pm, _, wpc, wgc, _ = control.stability_margins(sys_)
            _, pms, _, _, wcs, _ = control.stability_margins(sys_, returnall=True)
            dms = np.remainder(pms, 360.0) * np.pi / 180.0 / wcs
            dm, wdm = (dms.min(), wcs[np.argmin(dms)]) if dms.size else (np.inf, np.nan)
            rows.append([gm, pm, dm, wpc, wgc, wdm])
    return np.asarray(rows, float)


def _agreement(ours, ref):
    finite = np.isfinite(ours) & np.isfinite(ref)
    with np.errstate(all="ignore"):
        rel = np.abs(ours - ref) / np.maximum(np.abs(ref), 1e-300)
    rel = np.where(finite & (ref == 0), np.abs(ours), rel)
    pattern = (np.isnan(ours) != np.isnan(ref)) | (np.isinf(ours) != np.isinf(ref))
    pattern |= np.isinf(ours) & np.isinf(ref) & (np.sign(ours) != np.sign(ref))
    return float(np.max(rel[finite], initial=0.0)), int(pattern.sum())


def bench(name, nums, dens, sizes, repeats, n_ref, with_eig=True):
    rows = []
    for size in sizes:
        num, den = nums[:size], dens[:size]
        t0 = time.perf_counter()
        jax.block_until_ready(M.margins(num, den))
        first = time.perf_counter() - t0
        # python-control over the first n_ref systems, in `repeats` chunks interleaved with
        # the margins() repeats (so a change of machine load hits both sides alike)
        k = min(n_ref, size)
        tfs = _tfs(num[:k], den[:k])
        chunks = [c for c in np.array_split(np.arange(k), repeats) if c.size]
        t_jax, pc_rates = [], []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for chunk in chunks:
                t0 = time.perf_counter()
                jax.block_until_ready(M.margins(num, den))
                t_jax.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                for i in chunk:
                    control.stability_margins(tfs[i])
                pc_rates.append(chunk.size / (time.perf_counter() - t0))
        t_auto = statistics.median(t_jax)
        pc_rate = statistics.median(pc_rates)
        t_eig = np.nan
        if with_eig:
            jax.block_until_ready(M.margins(num, den, "eig"))
            t_eig, _ = _median_time(lambda num=num, den=den: M.margins(num, den, "eig"), repeats)
        flagged = float(np.mean(M.margins_flagged(num, den)))
        ref = _reference(tfs)
        m = M.margins(num[:k], den[:k])
        ours = np.stack([np.asarray(getattr(m, f)) for f in FIELDS], -1)
        worst, pattern = _agreement(ours, ref)
        row = dict(
            set=name, batch=size, first_call_s=first, median_s=t_auto,
            loops_per_s=size / t_auto, eig_loops_per_s=size / t_eig,
            python_control_loops_per_s=pc_rate, python_control_systems=k,
            ratio_vs_python_control=(size / t_auto) / pc_rate,
            fast_vs_eig=t_eig / t_auto, flagged_fraction=flagged,
            max_rel_diff=worst, pattern_mismatches=pattern,
        )  # fmt: skip
        rows.append(row)
        print(
            f"  {name:8s} B={size:6d}  {row['loops_per_s']:9.3g}/s  "
            f"(eig {row['eig_loops_per_s']:8.3g}/s)  "
            f"python-control {row['python_control_loops_per_s']:7.3g}/s  "
            f"ratio {row['ratio_vs_python_control']:7.0f}x  flagged {flagged:.4f}  "
            f"max rel diff {worst:.1e} ({pattern} pattern)  first call {first:.2f} s",
            flush=True,
        )
    return rows


def recompile_check(nums, dens):
    """Batch sizes inside one bucket add no trace of the compiled function."""
    before = dict(M.TRACE_COUNTS)
    sizes = [M.MIN_BUCKET * 4 - 3, M.MIN_BUCKET * 3, M.MIN_BUCKET * 2 + 1]  # one bucket
    for s in sizes:
        jax.block_until_ready(M.margins(nums[:s], dens[:s]))
    after = dict(M.TRACE_COUNTS)
    return dict(sizes=sizes, traces_before=before, traces_after=after,
                new_fast_traces=after["fast"] - before["fast"])  # fmt: skip


def _table(rows):
    head = ("| set | batch | margins loops/s | eig loops/s | python-control loops/s | ratio | "
            "flagged | max rel diff |\n|---|---|---|---|---|---|---|---|")  # fmt: skip
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['set']} | {r['batch']} | {r['loops_per_s']:.3g} | {r['eig_loops_per_s']:.3g} | "
            f"{r['python_control_loops_per_s']:.3g} | {r['ratio_vs_python_control']:.0f}x | "
            f"{r['flagged_fraction']:.4f} | {r['max_rel_diff']:.1e} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small batches, < 30 s")
    ap.add_argument("--sizes", type=str, default=None, help="comma-separated batch sizes")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--reference", type=int, default=None, help="python-control systems/size")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "margins_speed.json")
    args = ap.parse_args(argv)
    sizes = [256] if args.quick else [256, 4096, 65536]
    if args.sizes:
        sizes = [int(s) for s in args.sizes.split(",")]
    if min(sizes) < 1:
        ap.error("batch sizes must be positive")
    repeats = args.repeats or (3 if args.quick else 7)
    n_ref = args.reference or (60 if args.quick else 400)
    info = dict(
        platform=platform.platform(), python=platform.python_version(), numpy=np.__version__,
        jax=jax.__version__, control=control.__version__, backend=jax.default_backend(),
        cpu_count=os.cpu_count(), load_average_start=os.getloadavg(),
        x64=bool(jax.config.jax_enable_x64), repeats=repeats, quick=args.quick,
        min_bucket=M.MIN_BUCKET,
    )  # fmt: skip
    print(
        f"jax {jax.__version__}, python-control {control.__version__}, {os.cpu_count()} CPUs, "
        f"load {info['load_average_start'][0]:.1f}",
        flush=True,
    )
    n = max(sizes)
    sets = {"paper": paper_loops(n, 1), "random3": random_systems(n, 3, 2)}
    if not args.quick:
        sets["random6"] = random_systems(min(n, 4096), 6, 3)
    rows = []
    for name, (nums, dens) in sets.items():
        use = [s for s in sizes if s <= nums.shape[0]]
        rows += bench(name, nums, dens, use, repeats, n_ref, with_eig=not args.quick)
    recompile = recompile_check(*sets["paper"])
    info["load_average_end"] = os.getloadavg()
    worst = max(r["max_rel_diff"] for r in rows)
    pattern = sum(r["pattern_mismatches"] for r in rows)
    paper = [r for r in rows if r["set"] == "paper"]
    summary = dict(
        best_paper_ratio=max(r["ratio_vs_python_control"] for r in paper),
        best_paper_loops_per_s=max(r["loops_per_s"] for r in paper),
        target_ratio=1000.0, max_rel_diff=worst, pattern_mismatches=pattern,
        tolerance=TOLERANCE, agree=bool(worst <= TOLERANCE and pattern == 0),
        no_recompile_within_bucket=recompile["new_fast_traces"] == 0,
    )  # fmt: skip
    print()
    print(_table(rows))
    print(
        f"\nbest paper-loop ratio {summary['best_paper_ratio']:.0f}x (target 1000x); "
        f"max rel diff {worst:.1e} over finite margins, {pattern} inf/nan mismatches; "
        f"new traces within a bucket: {recompile['new_fast_traces']}; load "
        f"{info['load_average_start'][0]:.1f} -> {info['load_average_end'][0]:.1f}"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = dict(info=info, rows=rows, recompile=recompile, summary=summary)
    args.out.write_text(json.dumps(payload, indent=2, default=float) + "\n")
    print(f"wrote {args.out}")
    return 0 if summary["agree"] and summary["no_recompile_within_bucket"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
