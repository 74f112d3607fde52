"""Persistent-excitation levels from the simulation, as the per-axis inputs of ``analyze_batch``.

The closed loop measures, online and over the config window ``pe_window_s = (t0, t1)``
(a step counts when its start time ``t_k`` lies in ``[t0, t1)``, and only while the run is ok):

- ``pe_alpha0`` (3,): ``(1/T) int beta_d^T beta_d dt``, eq. (30), with ``beta_d`` the scaled
  basis the law actually uses (``direct_basis_gain`` included). One basis feeds all three
  columns of ``W_d``, so the value is the same for every axis -- which is what the per-axis
  reduction needs: ``d/dt (W_i^T beta_d) = -Gamma (beta_d^T beta_d) (e^T P b)_i``.
- ``pe_alpha1`` (3,): the same mean of ``Theta^T Theta``, eq. (62) (shared by the axes).
- ``pe_gamma`` (3,): ``sup_t |(e^T P b)_i|`` per axis. Eq. (29) is the sup of the *norm*
  ``||e^T P b||``, and the e-modification of (15) damps every axis with that norm. From
  per-axis sups only bounds follow: ``max_i s_i <= sup ||e^T P b|| <= (sum_i s_i^2)^(1/2)``
  (equal when one axis dominates at the peak, as in a pitch doublet). ``gamma_mode="norm"``
  (default) uses the upper bound for every axis, ``"axis_max"`` the lower bound,
  ``"per_axis"`` the stored per-axis sups.

Window choice (docs/analysis.md): the bounded linear picture is a statement about the loop
while it is excited, so the window should cover the manoeuvre and what follows it: from the
doublet start to the end of the run. ``alpha0`` is insensitive to it on the linear plant
(``beta_d`` is dominated by its trim part ``rho V^2 [1, alpha, ...]``: 0.1820 over the whole
run against 0.1886 from the doublet start, ``Gamma = 1e3``), ``gamma`` is not (it is a sup over
the transient).
"""

from __future__ import annotations

import numpy as np

from .. import parameters as pnames
from .coupling import case_of
from .transition import LAWS


def array_module(*values):
    """jax.numpy if any value is a JAX array (or tracer), else NumPy: the PE inputs may come
    from a traced run, so the predicted margins can be differentiated back to it (issue 9)."""
    import jax

    if any(isinstance(v, jax.Array) for v in values):
        import jax.numpy as jnp

        return jnp
    return np


GAMMA_MODES = ("norm", "axis_max", "per_axis")
DEFAULT_GAMMA_MODE = "norm"  # hafc analyze and the sweep root-locus figure


def analysis_law(direct: bool, indirect: str) -> str:
    """The law of section III that a closed-loop config runs (``SimConfig.direct/indirect``).

    direct only -> ``"direct"`` (31); Lyapunov indirect only -> ``"indirect"`` (61);
    direct + RLS -> ``"hybrid_rls"`` (72). Other combinations have no analysis in the paper.
    """
    if direct and indirect == "none":
        return "direct"
    if not direct and indirect == "lyapunov":
        return "indirect"
    if direct and indirect == "rls":
        return "hybrid_rls"
    raise ValueError(
        f"no bounded linear analysis for direct={direct}, indirect={indirect!r} "
        "(the paper analyses direct, Lyapunov indirect and hybrid direct + RLS)"
    )


def config_law(config) -> str | tuple[str, ...]:
    """The analysis' law of a closed-loop config (a ``SimConfig``, or the dict a results file
    stores): the paper's case name where the config's laws are one (``"direct"``,
    ``"indirect"``, ``"hybrid_rls"``), else the tuple of law names; ValueError where the laws
    have no analysis (``coupling.case_of``)."""
    if isinstance(config, dict):
        names = config.get("laws") or ()
        if not names:  # the keys before ``laws`` (SimConfig.law_names)
            indirect = config.get("indirect", "none")
            names = (("direct",) if config.get("direct") else ()) + (
                (indirect,) if indirect != "none" else ()
            )
    else:
        names = config.law_names
    return case_of(names)


def law_label(law) -> str:
    """A law as one word for files and messages: a paper case, or the law names joined by +."""
    return law if isinstance(law, str) else "+".join(law)


def pe_levels(pe_alpha0, pe_alpha1, pe_gamma, *, gamma_mode: str = DEFAULT_GAMMA_MODE) -> dict:
    """Metrics ``(N, 3)`` -> ``{"alpha0", "alpha1", "gamma_pe"}`` each ``(N, 3)`` float64.

    See the module docstring for ``gamma_mode``. NaN stays NaN (not-run rows). JAX arrays
    (traced or not) give JAX arrays, so the levels of a traced run can be differentiated
    through; NumPy inputs give NumPy arrays, as before.
    """
    if gamma_mode not in GAMMA_MODES:
        raise ValueError(f"unknown gamma_mode {gamma_mode!r}; expected one of {GAMMA_MODES}")
    xp = array_module(pe_alpha0, pe_alpha1, pe_gamma)
    a0, a1, g = (xp.atleast_2d(xp.asarray(v, np.float64)) for v in (pe_alpha0, pe_alpha1, pe_gamma))
    if gamma_mode == "norm":
        g = xp.broadcast_to(xp.sqrt(xp.sum(g**2, axis=-1, keepdims=True)), g.shape)
    elif gamma_mode == "axis_max":
        g = xp.broadcast_to(xp.max(g, axis=-1, keepdims=True), g.shape)
    shape = np.broadcast_shapes(a0.shape, a1.shape, g.shape)
    if xp is not np:
        return {"alpha0": xp.broadcast_to(a0, shape), "alpha1": xp.broadcast_to(a1, shape),
                "gamma_pe": xp.broadcast_to(g, shape)}  # fmt: skip
    return {k: np.ascontiguousarray(np.broadcast_to(v, shape)) for k, v in
            (("alpha0", a0), ("alpha1", a1), ("gamma_pe", g))}  # fmt: skip


def learning_inputs(params: dict, law: str) -> dict:
    """``LearningParams`` columns (``gamma, mu, lam, r``; arrays ``(N,)``) -> analysis inputs.

    The analysis reads ``r`` as the normalisation weight ``R`` of (17)-(18) for the indirect
    law and as the RLS covariance, frozen at its initial value ``R(0) = r I``, for hybrid RLS
    (the analysis is for a constant ``R``; (23) makes it decrease). Returned arrays ``(N, 1)``
    broadcast against the ``(N, 3)`` axes. JAX arrays (traced or not) give JAX arrays.
    """
    if not isinstance(law, str):  # a combination beyond the paper's: every parameter as given
        stems = {pnames.GROUP_OF.get(k, k) for k in params}
        return _learning_columns(params, {*stems, "gamma", "mu", "lam", "r"})
    if law not in LAWS:
        raise ValueError(f"unknown law {law!r}; expected one of {LAWS}")
    out = _learning_columns(params, ("gamma", "mu", "lam", "r"))
    xp = array_module(*out.values())
    if law == "indirect":
        out["gamma"] = xp.zeros_like(out["gamma"])
        out["mu"] = xp.zeros_like(out["mu"])
    else:
        out["lam"] = xp.zeros_like(out["lam"])
        if law == "direct":
            out["r"] = xp.zeros_like(out["r"])
        else:
            out["mu"] = xp.zeros_like(out["mu"])  # (72) is the direct law with mu = 0
    return out


def _learning_columns(params: dict, keys) -> dict:
    """``params[k]`` (0 where absent) as ``(N, 1)`` columns (scalars stay scalars); a per-axis
    group given by its members (``gamma_p``, ``gamma_q``, ``gamma_r``) as ``(N, 3)``."""
    xp = array_module(*params.values())
    out = {}
    for k in keys if isinstance(keys, tuple) else sorted(keys):
        members = pnames.AXIS_GROUPS.get(k, ())
        if k not in params and members and all(m in params for m in members):
            v = xp.stack([xp.asarray(params[m], np.float64) for m in members], axis=-1)
            out[k] = v.reshape(-1, 3)
            continue
        v = xp.asarray(params.get(k, 0.0), np.float64)
        out[k] = v.reshape(-1, 1) if v.ndim else v
    return out


def time_average(t, y, window=(0.0, np.inf)):
    """``(1/(b - a)) int_a^b y dt``, last axis time, with ``[a, b]`` the window clipped to the
    samples ``t`` (increasing) and ``y`` linear between samples: the window's ends need not be
    samples (they are interpolated), so no sample spacing is lost or added at either end.
    NaN when the clipped window is empty.
    """
    t = np.asarray(t, np.float64)
    y = np.asarray(y, np.float64)
    a, b = max(float(window[0]), t[0]), min(float(window[1]), t[-1])
    if not b > a:
        return np.full(y.shape[:-1], np.nan)
    inner = (t > a) & (t < b)
    ts = np.concatenate([[a], t[inner], [b]])
    ends = [np.apply_along_axis(lambda row, x=x: np.interp(x, t, row), -1, y) for x in (a, b)]
    ys = np.concatenate([ends[0][..., None], y[..., inner], ends[1][..., None]], axis=-1)
    return np.trapezoid(ys, ts, axis=-1) / (b - a)
