"""The linear models and the analysis' loops in the formats the field uses.

- python-control: :func:`statespace` (a block of ``hafc linearize``'s report: ``longitudinal``,
  ``lateral``, ``full`` or ``rate_form``) -> ``control.StateSpace`` with named states, inputs
  and outputs; :func:`loop_transfer_functions` / :func:`loop_statespace` (the bounded linear
  analysis' loops of one combination and axis: the learning-rate loop of eqs. (37)-(38), (64),
  the loop broken at the plant input, where a delay acts, and at the adaptive signal) ->
  ``control.TransferFunction`` / ``StateSpace``; :func:`file_loops` reads a combination's
  ``kp, ki, g, c`` (and learning inputs) from a results file's ``analysis/`` group.
- MATLAB: :func:`mat_dict` / :func:`write_mat` (``scipy.io.savemat``; ``lon_A, lon_B, lon_C,
  lon_D``, ``lat_*``, ``full_*``, ``rate_A1, rate_A2, rate_B``, state/input names as cell
  arrays, the trim as a struct).

python-control and scipy are optional (test extras): imported when a function needs them, with
a one-line :class:`ExportError` naming the package to install where one is missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

BLOCKS = ("longitudinal", "lateral", "full", "rate_form")
LOOPS = ("learning_rate", "plant_input", "adaptive_signal")
RATES = ("p", "q", "r")


class ExportError(ValueError):
    """An export that cannot be made (a missing optional package, an unknown block); one line."""


def _control():
    try:
        import control
    except ImportError:
        raise ExportError(
            'python-control is not installed (pip install control, or pip install -e ".[test]")'
        ) from None
    return control


def _scipy_io():
    try:
        import scipy.io
    except ImportError:
        raise ExportError(
            "scipy is not installed; `--format mat` writes MATLAB files with scipy.io "
            "(pip install scipy)"
        ) from None
    return scipy.io


def block_matrices(report: dict, block: str) -> dict:
    """``{A, B, C, D, states, inputs, outputs}`` of one block of a linearize report (plain
    NumPy; outputs = states, C = I, D = 0)."""
    if block not in BLOCKS:
        raise ExportError(f"unknown block {block!r}; one of {', '.join(BLOCKS)}")
    b = report[block]
    A, B = np.asarray(b["A"], float), np.asarray(b["B"], float)
    C = np.asarray(b.get("C", np.eye(A.shape[0])), float)
    D = np.asarray(b.get("D", np.zeros((C.shape[0], B.shape[1]))), float)
    return {
        "A": A,
        "B": B,
        "C": C,
        "D": D,
        "states": list(b["states"]),
        "inputs": list(b["inputs"]),
        "outputs": list(b.get("outputs", b["states"])),
    }


def statespace(report: dict, block: str = "longitudinal"):
    """``control.StateSpace`` of one block of ``hafc linearize``'s report (``--format json``)."""
    ct = _control()
    m = block_matrices(report, block)
    return ct.ss(
        m["A"], m["B"], m["C"], m["D"], states=m["states"], inputs=m["inputs"],
        outputs=m["outputs"], name=f"gtm_{block}",
    )  # fmt: skip


def loop_polynomials(kp, ki, *, g, c, law="direct", **learn) -> dict[str, tuple]:
    """``{loop: (num, den)}`` (NumPy, highest power first, leading zeros dropped) of the
    analysis' loops for one axis: ``hafc_jax.analysis.loops``' own functions."""
    from .analysis.loops import loop_adaptive_signal, loop_learning_rate, loop_plant_input

    out = {
        "learning_rate": loop_learning_rate(law, kp, ki, **learn),
        "plant_input": loop_plant_input(kp, ki, g, c),
        "adaptive_signal": loop_adaptive_signal(kp, ki, g, c),
    }
    return {k: (_trim(np.asarray(n)), _trim(np.asarray(d))) for k, (n, d) in out.items()}


def _trim(p: np.ndarray) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, float))
    nz = np.flatnonzero(p != 0)
    return p[nz[0] :] if nz.size else np.zeros(1)


def loop_transfer_functions(kp, ki, *, g, c, law="direct", **learn) -> dict:
    """``{loop: control.TransferFunction}`` of :func:`loop_polynomials`."""
    ct = _control()
    return {
        k: ct.tf(n, d, name=k)
        for k, (n, d) in loop_polynomials(kp, ki, g=g, c=c, law=law, **learn).items()
    }


def loop_statespace(kp, ki, *, g, c, loop="plant_input", law="direct", **learn):
    """``control.StateSpace`` (a minimal realisation by python-control's ``tf2ss``) of one
    analysis loop."""
    ct = _control()
    if loop not in LOOPS:
        raise ExportError(f"unknown loop {loop!r}; one of {', '.join(LOOPS)}")
    n, d = loop_polynomials(kp, ki, g=g, c=c, law=law, **learn)[loop]
    return ct.tf2ss(n, d, name=loop)


def file_loops(path, combination: int, axis: str = "q", *, statespace_form: bool = False):
    """The analysis loops of one combination and rate axis of a results file that ``hafc
    analyze`` has run on: ``{loop: TransferFunction}`` (or ``StateSpace``)."""
    from .io.analysis_store import read_analysis

    if axis not in RATES:
        raise ExportError(f"axis must be one of p, q, r, got {axis!r}")
    fields, attrs = read_analysis(path)
    n = fields["kp"].shape[0]
    if not 0 <= combination < n:
        raise ExportError(f"combination must be in 0..{n - 1}, got {combination}")
    i = RATES.index(axis)
    keys = ("kp", "ki", "g", "c", "gamma", "mu", "lam", "r", "alpha0", "alpha1", "gamma_pe")
    v = {k: float(fields[k][combination, i]) for k in keys}
    if not np.isfinite(v["g"]):
        raise ExportError(f"combination {combination} was not analysed")
    law = str(attrs.get("law", "direct"))
    learn = {k: v[k] for k in ("gamma", "mu", "lam", "r", "alpha0", "alpha1", "gamma_pe")}
    if statespace_form:
        return {
            k: loop_statespace(v["kp"], v["ki"], g=v["g"], c=v["c"], loop=k, law=law, **learn)
            for k in LOOPS
        }
    return loop_transfer_functions(v["kp"], v["ki"], g=v["g"], c=v["c"], law=law, **learn)


def mat_dict(report: dict) -> dict:
    """A ``scipy.io.savemat`` mapping of a linearize report: ``<blk>_A, _B, _C, _D`` and
    ``<blk>_states, _inputs`` (cell arrays) for ``lon``, ``lat``, ``full``; ``rate_A1, rate_A2,
    rate_B`` (Eq. (1), per rad); ``trim`` (a struct of the trim numbers); the condition."""
    out: dict = {}
    for block, short in (("longitudinal", "lon"), ("lateral", "lat"), ("full", "full")):
        if block not in report:
            continue
        m = block_matrices(report, block)
        for k in ("A", "B", "C", "D"):
            out[f"{short}_{k}"] = m[k]
        for k in ("states", "inputs", "outputs"):
            out[f"{short}_{k}"] = np.array(m[k], dtype=object)
    rf = report.get("rate_form", {})
    for k in ("A1", "A2", "B"):
        if k in rf:
            out[f"rate_{k}"] = np.asarray(rf[k], float)
    for k in ("rates", "x", "inputs"):
        if k in rf:
            out[f"rate_{k}"] = np.array(rf[k], dtype=object)
    out["trim"] = {k: float(v) for k, v in report.get("trim", {}).items()}
    for k in ("damage_case", "eas_kt", "altitude_ft"):
        if k in report:
            out[k] = float(report[k])
    return out


def write_mat(path, report: dict) -> Path:
    """Write :func:`mat_dict` of ``report`` as a MATLAB (v5) file readable by scipy.io and
    MATLAB's ``load``."""
    sio = _scipy_io()
    path = Path(path)
    sio.savemat(path, mat_dict(report), oned_as="column")
    return path
