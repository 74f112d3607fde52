"""The paper's simulation claims (issue 3, C1-C6), evaluated on the results of its sweeps.

Each claim is judged from the files `hafc paper` writes (one per spec in sweeps/, named after
the spec) with fixed, stated thresholds; a claim that does not hold is reported as such with
its numbers, never tuned. Conventions:

* A failed run (status diverged or non-finite) has a pitch-rate ISE covering only the time
  before its failure, so for "lower ISE is better" comparisons it counts as +inf (worse than
  any run that finished) and it is left out of high-frequency comparisons.
* "Comes back to no adaptation": the same status as the no-adaptation run and pitch-rate ISEs
  within a factor ``SAME_AS_NONE = 1.25`` (the paper's "essentially the same" response in
  Figs. 6 and 10; a 25 % ISE difference is about what separates visibly different traces);
  where both failed, also failure times within 10 % (the same divergence).
* "No high-frequency growth": the HF fraction stays within ``HF_TOLERANCE = 1.10`` times the
  reference run's (10 % headroom for the FFT-window noise of the measure).
* Monotone trends are strict, step by step along the sorted grid axis.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

SAME_AS_NONE = 1.25
HF_TOLERANCE = 1.10
PITCH = 1
# The run length the thresholds above were set at and the verdicts stated at (the study's 20 s,
# configs/gtm_damaged_wing.toml). A file of shorter runs gets "not checked at this length": at
# 3 s, for instance, C1 and C2 read "holds" where the 20 s runs say "does not hold" (issue 11).
# Its reading is still given in the evidence, marked as such.
MIN_DURATION_S = 20.0


@dataclass
class Claim:
    id: str
    statement: str
    holds: bool | None  # None: not evaluated (its sweep file is missing)
    evidence: str
    values: dict = field(default_factory=dict)
    # where the verdict came from: {file, duration_s, dt, plant, grid} of each file read
    runs: list = field(default_factory=list)
    too_short: bool = False  # runs shorter than MIN_DURATION_S: no verdict

    def __post_init__(self):
        if self.holds is not None:
            self.holds = bool(self.holds)  # not numpy's bool: JSON and `is` comparisons

    @property
    def verdict(self) -> str:
        if self.too_short:
            return "not checked at this length"
        return {True: "holds", False: "does not hold", None: "not evaluated"}[self.holds]


TEXT = {
    "C1": ("mu = 0: pitch-rate ISE falls as Gamma rises; no adaptation is worst"),
    "C2": ("the high-frequency fraction of the pitch-rate error rises with Gamma"),
    "C3": (
        "at a high Gamma (each non-zero Gamma in the file): raising mu lowers the HF fraction "
        "and raises the ISE; a large mu comes back to no adaptation"
    ),
    "C4": (
        "Lyapunov indirect at a high Lambda (each non-zero Lambda in the file): R = 1e2 "
        "attenuates the HF content of R = 0; R = Lambda comes back to no adaptation"
    ),
    "C5": (
        "hybrid RLS, Gamma = 1e2: ISE falls with R without HF growth; on the linear plant "
        "the indirect weights' error falls with R"
    ),
    "C6": ("hybrid RLS tracks better than the direct law alone at the same Gamma = 1e2"),
}


# ----------------------------------------------------------------- pure checks on arrays


def strictly_monotone(y, decreasing: bool) -> bool:
    y = np.asarray(y, dtype=float)
    with np.errstate(invalid="ignore"):  # inf - inf (two failed runs) is nan: not monotone
        d = np.diff(y)
    return bool(len(y) >= 2 and (np.all(d < 0) if decreasing else np.all(d > 0)))


def same_as_none(ise_a, ok_a, ise_b, ok_b, fail_a=np.inf, fail_b=np.inf) -> bool:
    """Same outcome as the no-adaptation run: same status, ISEs within SAME_AS_NONE, and for
    two failed runs failure times within 10 % (the same divergence, ISE up to it)."""
    if bool(ok_a) != bool(ok_b) or not (ise_a > 0 and ise_b > 0):
        return False
    if not ok_a and not abs(fail_a - fail_b) <= 0.1 * max(fail_a, fail_b):
        return False
    return max(ise_a, ise_b) / min(ise_a, ise_b) <= SAME_AS_NONE


def ise_for_ranking(ise, ok):
    """Pitch-rate ISE with failed runs at +inf."""
    return np.where(np.asarray(ok, bool), np.asarray(ise, dtype=float), np.inf)


# ----------------------------------------------------------------- reading a sweep file


@dataclass
class Series:
    x: np.ndarray
    ise: np.ndarray  # pitch-rate ISE
    hf: np.ndarray
    ok: np.ndarray
    fail_t: np.ndarray
    combos: np.ndarray
    extra: dict


def series(res, axis: str, where: dict[str, float], metrics=()) -> Series:
    """Finished combinations with ``where`` (axis: value), sorted along ``axis``."""
    m = res.done.copy()
    for a, v in where.items():
        m &= np.isclose(res.param(a), v, rtol=1e-9, atol=1e-300)
    c = np.flatnonzero(m)
    c = c[np.argsort(res.param(axis)[c], kind="stable")]
    ise = res.metric("ise")[c, PITCH]
    extra = {k: res.metric(k)[c] for k in metrics}
    fail_t = (
        res.metric("failure_time_s")[c]
        if "failure_time_s" in res.metric_names
        else np.full(len(c), np.inf)
    )
    return Series(
        res.param(axis)[c],
        ise,
        res.metric("hf_fraction")[c],
        res.metric("status")[c] == 0,
        fail_t,
        c,
        extra,
    )


def _fmt(xs) -> str:
    return "[" + ", ".join(f"{float(v):.3g}" for v in xs) + "]"


def _failed_txt(s: Series, sym: str) -> str:
    bad = s.x[~s.ok]
    return f"; failed runs at {sym} = {_fmt(bad)}" if len(bad) else ""


# ----------------------------------------------------------------- the claims


def c1(res) -> Claim:
    s = series(res, "gamma", {"mu": 0.0})
    r = ise_for_ranking(s.ise, s.ok)
    on = s.x > 0
    falls = strictly_monotone(r[on], decreasing=True)
    worst = bool(s.x[0] == 0 and np.all(r[0] >= r[on]))
    return Claim(
        "C1",
        TEXT["C1"],
        falls and worst,
        f"Gamma = {_fmt(s.x)}: ISE_q = {_fmt(s.ise)}{_failed_txt(s, 'Gamma')}; falls "
        f"strictly: {falls}; Gamma = 0 worst: {worst}",
        {"gamma": s.x.tolist(), "ise_q": s.ise.tolist(), "ok": s.ok.tolist()},
    )


def c2(res) -> Claim:
    s = series(res, "gamma", {"mu": 0.0})
    keep = (s.x > 0) & s.ok
    rises = strictly_monotone(s.hf[keep], decreasing=False)
    return Claim(
        "C2",
        TEXT["C2"],
        rises,
        f"Gamma = {_fmt(s.x)}: HF fraction = {_fmt(s.hf)}{_failed_txt(s, 'Gamma')} (failed runs "
        f"left out); rises strictly: {rises}",
        {"gamma": s.x.tolist(), "hf_fraction": s.hf.tolist(), "ok": s.ok.tolist()},
    )


def _high_values(res, axis: str) -> list[float]:
    """The non-zero values of ``axis`` among finished runs (the "high" rates a claim is read at)."""
    v = np.unique(res.param(axis)[res.done])
    return [float(x) for x in v if x > 0]


def _c3_at(res, gamma: float, none: Series) -> tuple[bool, str, dict]:
    s = series(res, "mu", {"gamma": gamma})
    r = ise_for_ranking(s.ise, s.ok)
    hf_falls = strictly_monotone(s.hf[s.ok], decreasing=True)
    ise_rises = strictly_monotone(r, decreasing=False)
    back = bool(len(none.x)) and same_as_none(
        s.ise[-1], s.ok[-1], none.ise[0], none.ok[0], s.fail_t[-1], none.fail_t[0]
    )
    text = (
        f"Gamma = {gamma:.3g}, mu = {_fmt(s.x)}: ISE_q = {_fmt(s.ise)}, HF = {_fmt(s.hf)}"
        f"{_failed_txt(s, 'mu')}; HF falls: {hf_falls}, ISE rises: {ise_rises}, "
        f"largest mu within x{SAME_AS_NONE} of no adaptation: {back}"
    )
    data = {"mu": s.x.tolist(), "ise_q": s.ise.tolist(), "hf_fraction": s.hf.tolist()}
    data["ok"] = s.ok.tolist()
    return hf_falls and ise_rises and back, text, data


def c3(res) -> Claim:
    """Read at every non-zero Gamma in the file; holds if it holds at one of them ("a high
    Gamma": which Gamma is high depends on the basis scaling, docs/controller.md)."""
    none = series(res, "mu", {"gamma": 0.0})
    none_txt = (
        f"{none.ise[0]:.3g} ({'ok' if none.ok[0] else 'failed'})" if len(none.x) else "missing"
    )
    verdicts = {g: _c3_at(res, g, none) for g in _high_values(res, "gamma")}
    return Claim(
        "C3",
        TEXT["C3"],
        any(v[0] for v in verdicts.values()),
        f"no adaptation ISE_q = {none_txt}; " + "; ".join(v[1] for v in verdicts.values()),
        {f"gamma={g:g}": v[2] for g, v in verdicts.items()},
    )


def _c4_at(res, lam: float, none: Series) -> tuple[bool, str, dict]:
    s = series(res, "r", {"lam": lam})
    i0 = np.flatnonzero(s.x == 0)
    i2 = np.flatnonzero(np.isclose(s.x, 1e2))
    attenuates = bool(
        len(i0) and len(i2) and s.ok[i0[0]] and s.ok[i2[0]] and s.hf[i2[0]] < s.hf[i0[0]]
    )
    ilam = np.flatnonzero(np.isclose(s.x, lam))
    back = bool(len(ilam) and len(none.x)) and same_as_none(
        s.ise[ilam[0]], s.ok[ilam[0]], none.ise[0], none.ok[0], s.fail_t[ilam[0]], none.fail_t[0]
    )
    text = (
        f"Lambda = {lam:.3g}, R = {_fmt(s.x)}: ISE_q = {_fmt(s.ise)}, HF = {_fmt(s.hf)}"
        f"{_failed_txt(s, 'R')}; HF(R=1e2) < HF(R=0): {attenuates}; "
        f"R = Lambda within x{SAME_AS_NONE} of no adaptation: {back}"
    )
    data = {"r": s.x.tolist(), "ise_q": s.ise.tolist(), "hf_fraction": s.hf.tolist()}
    data["ok"] = s.ok.tolist()
    return attenuates and back, text, data


def c4(res) -> Claim:
    """Read at every non-zero Lambda in the file; holds if it holds at one of them."""
    none = series(res, "r", {"lam": 0.0})
    verdicts = {lam: _c4_at(res, lam, none) for lam in _high_values(res, "lam")}
    return Claim(
        "C4",
        TEXT["C4"],
        any(v[0] for v in verdicts.values()),
        f"no adaptation ISE_q = {_fmt(none.ise)}; " + "; ".join(v[1] for v in verdicts.values()),
        {f"lam={lam:g}": v[2] for lam, v in verdicts.items()},
    )


def c5(res, res_linear=None) -> Claim:
    s = series(res, "r", {"gamma": 1e2})
    r = ise_for_ranking(s.ise, s.ok)
    on = s.x > 0
    falls = strictly_monotone(r[on], decreasing=True)
    hf_ok = bool(s.ok[0] and np.all(s.hf[on & s.ok] <= HF_TOLERANCE * s.hf[0]))
    holds = falls and hf_ok
    text = (
        f"GTM, R = {_fmt(s.x)}: ISE_q = {_fmt(s.ise)}, HF = {_fmt(s.hf)}"
        f"{_failed_txt(s, 'R')}; ISE falls: {falls}; HF <= x{HF_TOLERANCE} of R = 0: {hf_ok}"
    )
    values = {
        "r": s.x.tolist(),
        "ise_q": s.ise.tolist(),
        "hf_fraction": s.hf.tolist(),
        "ok": s.ok.tolist(),
    }
    if res_linear is not None:
        lin = series(res_linear, "r", {"gamma": 1e2}, metrics=("indirect_error",))
        err = lin.extra["indirect_error"]
        keep = (lin.x > 0) & lin.ok & np.isfinite(err)
        err_falls = strictly_monotone(err[keep], decreasing=True)
        holds = holds and err_falls
        text += (
            f"; linear plant, R = {_fmt(lin.x)}: indirect weight error = {_fmt(err)}"
            f"{_failed_txt(lin, 'R')}; falls: {err_falls}"
        )
        values["linear_indirect_error"] = err.tolist()
    else:
        text += "; linear-plant part not evaluated (no c5 linear sweep file)"
        holds = None if holds else holds
    return Claim("C5", TEXT["C5"], holds, text, values)


def c6(res) -> Claim:
    s = series(res, "r", {"gamma": 1e2})
    on = np.flatnonzero((s.x > 0) & s.ok)
    i0 = np.flatnonzero(s.x == 0)
    better = bool(len(on) and len(i0) and (not s.ok[i0[0]] or s.ise[on[-1]] < s.ise[i0[0]]))
    best_txt = f"{s.ise[on[-1]]:.3g} at R = {s.x[on[-1]]:.3g}" if len(on) else "none finished"
    direct_txt = (
        f"{s.ise[i0[0]]:.3g} ({'ok' if s.ok[i0[0]] else 'failed'})" if len(i0) else "missing"
    )
    return Claim(
        "C6",
        TEXT["C6"],
        better,
        f"ISE_q hybrid (largest finished R) = {best_txt}; direct alone (R = 0) = {direct_txt}",
        {"r": s.x.tolist(), "ise_q": s.ise.tolist(), "ok": s.ok.tolist()},
    )


FILES = {
    "fig04": "fig04_direct_gamma.h5",
    "fig06": "fig06_direct_mu.h5",
    "fig10": "fig10_indirect_R.h5",
    "fig13": "fig13_hybrid_rls_R.h5",
    "c5_linear": "c5_hybrid_rls_R_linear.h5",
}
STATEMENTS = {
    "C1": ("fig04", c1),
    "C2": ("fig04", c2),
    "C3": ("fig06", c3),
    "C4": ("fig10", c4),
    "C5": ("fig13", c5),
    "C6": ("fig13", c6),
}


def run_of(res) -> dict:
    """What a verdict from this file stands on: its run length, step, plant and grid."""
    try:
        cfg = json.loads(res.attr("config_json") or "{}")
    except ValueError:
        cfg = {}
    return {
        "file": res.path.name,
        "duration_s": cfg.get("duration_s"),
        "dt": cfg.get("dt"),
        "plant": cfg.get("plant"),
        "grid": {a: [float(v) for v in np.asarray(vals)] for a, vals in res.axes.items()},
    }


def _gate(claim: Claim, runs: list[dict], min_duration_s: float) -> Claim:
    claim.runs = runs
    short = [r for r in runs if r["duration_s"] is not None and r["duration_s"] < min_duration_s]
    if short and claim.holds is not None:
        lengths = ", ".join(f"{r['file']}: {r['duration_s']:g} s" for r in short)
        claim.evidence = (
            f"runs shorter than the {min_duration_s:g} s the claim is checked at ({lengths}); "
            f"their reading, not a verdict: {claim.verdict}. " + claim.evidence
        )
        claim.too_short, claim.holds = True, None
    return claim


def evaluate(results_dir: str | Path, min_duration_s: float = MIN_DURATION_S) -> list[Claim]:
    """Every claim from the sweep files in ``results_dir`` (missing file: not evaluated; runs
    shorter than ``min_duration_s``: not checked at this length), each with the run length and
    grid of the files it was read from."""
    from hafc_jax.io import Results

    d = Path(results_dir)
    out = []
    for cid, (key, fn) in STATEMENTS.items():
        path = d / FILES[key]
        if not path.is_file():
            out.append(Claim(cid, TEXT[cid], None, f"{path.name} not found"))
            continue
        with Results(path) as res:
            runs = [run_of(res)]
            if cid == "C5" and (d / FILES["c5_linear"]).is_file():
                with Results(d / FILES["c5_linear"]) as lin:
                    runs.append(run_of(lin))
                    claim = fn(res, lin)
            else:
                claim = fn(res)
        out.append(_gate(claim, runs, min_duration_s))
    return out


def _run_text(c: Claim) -> str:
    if not c.runs:
        return ""
    parts = []
    for r in c.runs:
        n = int(np.prod([len(v) for v in r["grid"].values()])) if r["grid"] else 0
        dur = f"{r['duration_s']:g} s" if r["duration_s"] is not None else "? s"
        dt = f", dt {r['dt']:g} s" if r["dt"] is not None else ""
        parts.append(f"{r['file']}: {dur}{dt}, {n} combinations")
        parts[-1] += " (" + ", ".join(f"{a} {len(v)}" for a, v in r["grid"].items()) + ")"
    return "; ".join(parts)


def to_markdown(claims: list[Claim]) -> str:
    lines = [
        "| claim | statement | verdict | from | evidence |",
        "|---|---|---|---|---|",
    ]
    for c in claims:
        lines.append(f"| {c.id} | {c.statement} | {c.verdict} | {_run_text(c)} | {c.evidence} |")
    return "\n".join(lines) + "\n"


def write(claims: list[Claim], out_dir: str | Path) -> tuple[Path, Path]:
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    md, js = d / "claims.md", d / "claims.json"
    md.write_text(to_markdown(claims))
    js.write_text(json.dumps([asdict(c) | {"verdict": c.verdict} for c in claims], indent=1))
    return md, js
