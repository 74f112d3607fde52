"""One-off check that a refactor of the adaptive laws changed no number (issue 17).

``record DIR`` runs five reference configurations (a batch of 8 learning rates each, 2 s) and
saves every metric, history and final weight to ``DIR/<case>.npz``; ``compare DIR`` runs them
again and prints, per case, the largest relative difference over every leaf and whether the
leaves are bitwise equal (signed zeros identified: ``a + 0.0``). Run ``record`` with the code
before the change and ``compare`` after it:

    python benchmarks/laws_equivalence.py record .equiv     # before
    python benchmarks/laws_equivalence.py compare .equiv    # after

Only the public API is used (``load_config`` with the config keys of either version,
``default_params``, ``simulate_batch``), so the same script runs on both sides.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

GTM = "configs/gtm_damaged_wing.toml"
LIN = "configs/linear_damaged_wing.toml"
GAMMAS = np.array([0.0, 10.0, 100.0, 300.0, 1e3, 2e3, 5e3, 1e4])
CASES = {
    "a_gtm_direct": (GTM, {"direct": True, "indirect": "none"}, {"gamma": GAMMAS, "mu": 0.05}),
    "b_gtm_rls": (GTM, {"direct": True, "indirect": "rls"}, {"gamma": GAMMAS, "r": 10.0}),
    "c_gtm_lyapunov": (
        GTM,
        {"direct": False, "indirect": "lyapunov"},
        {"lam": GAMMAS * 10.0, "eta": 0.1, "r": 1.0},
    ),
    "d_linear_rls": (LIN, {"direct": True, "indirect": "rls"}, {"gamma": GAMMAS, "r": 10.0}),
    "e_gtm_sampled": (
        GTM,
        {"direct": True, "indirect": "none", "controller": "sampled"},
        {"gamma": GAMMAS, "mu": 0.05},
    ),
}


def _flat(tree, prefix=""):
    out = {}
    for name, leaf in tree._asdict().items():
        if hasattr(leaf, "_asdict"):
            out.update(_flat(leaf, f"{prefix}{name}."))
        else:
            out[f"{prefix}{name}"] = np.asarray(leaf)
    return out


def run_case(case: str) -> dict:
    import hafc_jax
    from hafc_jax.closed_loop import default_params, expand_axis_groups, load_config, simulate_batch

    hafc_jax.enable_x64()
    path, keys, learning = CASES[case]
    config = load_config(path, {"duration_s": 2.0, **keys}, parse_strings=False)
    n = len(GAMMAS)
    overrides = {k: np.broadcast_to(np.asarray(v, float), (n,)) for k, v in learning.items()}
    overrides = expand_axis_groups(overrides)  # gamma -> gamma_p, gamma_q, gamma_r (per axis)
    base = default_params(config)
    params = base._replace(
        **{f: np.broadcast_to(np.asarray(getattr(base, f)), (n,)) for f in base._fields},
    )
    params = params._replace(**{k: np.asarray(v) for k, v in overrides.items()})
    return _flat(simulate_batch(config, params))


def compare(ref: dict, new: dict) -> tuple[float, bool, list[str]]:
    worst, bitwise, missing = 0.0, True, sorted(set(ref) ^ set(new))
    for k in sorted(set(ref) & set(new)):
        a, b = ref[k], new[k]
        if a.shape != b.shape:
            missing.append(f"{k} shape {a.shape} vs {b.shape}")
            continue
        if a.dtype.kind == "f":
            both = np.isfinite(a) & np.isfinite(b)
            same_nonfinite = np.array_equal(a[~both], b[~both], equal_nan=True)
            den = np.maximum(np.abs(a[both]), 1e-300)
            rel = np.abs(a[both] - b[both]) / den
            worst = max(worst, float(rel.max(initial=0.0)) if same_nonfinite else np.inf)
            bitwise &= (a + 0.0).tobytes() == (b + 0.0).tobytes()
        else:
            bitwise &= np.array_equal(a, b)
            worst = max(worst, 0.0 if np.array_equal(a, b) else np.inf)
    return worst, bitwise, missing


def main(argv: list[str]) -> int:
    mode, folder = argv[0], Path(argv[1])
    cases = argv[2:] or list(CASES)
    folder.mkdir(parents=True, exist_ok=True)
    for case in cases:
        new = run_case(case)
        if mode == "record":
            np.savez(folder / f"{case}.npz", **new)
            print(f"{case}: {len(new)} leaves recorded")
            continue
        with np.load(folder / f"{case}.npz") as f:
            ref = {k: f[k] for k in f.files}
        worst, bitwise, missing = compare(ref, new)
        status = ", ".join(str(s) for s in np.unique(new["metrics.status"]))
        print(
            f"{case}: {len(ref)} leaves, max relative difference {worst:.3g},"
            f" bitwise {bitwise}, statuses {status}"
            + (f", MISMATCHED {missing}" if missing else "")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
