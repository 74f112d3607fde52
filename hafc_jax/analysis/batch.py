"""The bounded linear analysis of a batch of runs, as nested NamedTuples (``analyze``).

``analyze`` takes one value per run and axis (the PE levels measured by the simulation,
metrics ``pe_alpha0``, ``pe_alpha1``, ``pe_gamma``) and returns a ``BatchAnalysis``: the inputs,
the coupling, the characteristic polynomial, the exact eigenvalues, the approximations of the
law (one ``Approximation`` per name of ``approximations.REGIMES``) and the margins of the two
loops (``margins.Margins``), every array real with the run batch first. Only ``hafc_jax.io``
flattens it into named datasets (``flat.flatten_analysis``); ``analyze_batch`` is
that flat form, kept for callers of the earlier API.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..cache.programs import disk_jit
from ._precision import check_precision
from .approximations import REGIMES, exact_radius, relative_errors
from .coupling import case_of, coupling_of, law_names
from .flat import flatten_analysis
from .loops import loop_learning_rate, loop_plant_input
from .margins import Margins, margins
from .roots import poly_roots
from .transition import characteristic_polynomial


class Inputs(NamedTuple):
    """The analysis' inputs (``analyze``'s first argument: each a scalar, ``(N, 1)``, ``(1, 3)``
    or ``(N, 3)``), and what it was given, broadcast to (N, 3) (``BatchAnalysis.inputs``)."""

    kp: np.ndarray
    ki: np.ndarray
    gamma: np.ndarray
    mu: np.ndarray
    lam: np.ndarray
    r: np.ndarray
    alpha0: np.ndarray
    alpha1: np.ndarray
    gamma_pe: np.ndarray

    @classmethod
    def split(cls, values) -> tuple["Inputs", dict]:
        """The inputs named in the mapping ``values`` (kp, ki, the learning rates, the PE levels)
        and the rest of it (a law's own parameters: ``nu``, ``sigma``, ...), for ``analyze``."""
        missing = [k for k in cls._fields if k not in values]
        if missing:
            raise TypeError(f"analysis inputs: {', '.join(missing)} not given")
        rest = {k: v for k, v in values.items() if k not in cls._fields}
        return cls(**{k: values[k] for k in cls._fields}), rest


class Coupling(NamedTuple):
    g: np.ndarray  # adaptive coupling on b^T P e
    c: np.ndarray  # self-damping of the adaptive signal, 1/s


class Eigen(NamedTuple):
    real: np.ndarray  # (N, 3, 3)
    imag: np.ndarray


class Approximation(NamedTuple):
    kp_bar: np.ndarray
    ki_bar: np.ndarray
    radius: np.ndarray
    err_pair: np.ndarray
    err_real: np.ndarray
    err_radius: np.ndarray


class LoopMargins(NamedTuple):
    lr: Margins  # the learning-rate loop H(s)
    plant: Margins  # the loop broken at the plant input (where a control delay acts)


class BatchAnalysis(NamedTuple):
    law: str
    inputs: Inputs
    coupling: Coupling
    charpoly: np.ndarray  # (N, 3, 4)
    eig: Eigen
    radius_exact: np.ndarray
    approximations: dict  # {REGIMES name: Approximation} for the law's approximations
    margins: LoopMargins


def analyze_batch(inputs: Inputs, law, **law_params):
    """``analyze``'s result flattened into named real arrays (``flat.flatten_analysis``).
    Float64 only, as ``analyze`` (``PrecisionError`` when JAX's x64 is off)."""
    check_precision("analyze_batch")
    return flatten_analysis(analyze(inputs, law, **law_params))


def analyze(inputs: Inputs, law, **law_params) -> BatchAnalysis:
    """Per-axis bounded linear analysis of a batch.

    ``inputs`` is an ``Inputs(kp, ki, gamma, mu, lam, r, alpha0, alpha1, gamma_pe)`` (the PI
    gains, the learning rates of (9), (17)-(18) and (23), the PE levels of the runs;
    ``Inputs.split`` takes them from a mapping). Every input is a scalar (all runs and axes),
    ``(N, 1)`` (one value per run, all axes), ``(1, 3)`` (one value per axis ``[p, q, r]``, all
    runs, e.g. the gains) or ``(N, 3)``; they broadcast to ``(N, 3)``. A 1-D array is refused:
    ``(3,)`` could be three runs or three axes.
    ``law`` in ``("direct", "indirect", "hybrid_rls")`` (the paper's cases), or a tuple of law
    names (``hafc_jax/laws``: their coupling is the sum of the laws' ``coupling``,
    ``coupling.coupling_of``), whose own learning parameters (``nu``, ``sigma``, ...) come as
    keywords ``law_params``, broadcast as the others.

    Arrays are ``(N, 3)`` unless noted: ``charpoly`` ``(N, 3, 4)``, ``eig`` ``(N, 3, 3)``
    (exact roots); margins are ``margins.Margins`` of the learning-rate loop and of the
    plant-input loop. The stored names (``flat.flatten_analysis``) are listed in docs/analysis.md.

    Runs in float64 only: raises ``PrecisionError`` (a ``ValueError``) when JAX's x64 is off
    (``hafc_jax.enable_x64()`` switches it on) unless ``HAFC_JAX_X64=0`` asks for float32.
    """
    check_precision("analyze")
    if not isinstance(inputs, Inputs):
        raise TypeError(
            f"analyze: inputs must be an analysis.Inputs(kp, ki, gamma, mu, lam, r, alpha0, "
            f"alpha1, gamma_pe), not {type(inputs).__name__}"
        )
    law = case_of(law_names(law))  # a paper case stays its name; ValueError if unknown
    extra = tuple(law_params)
    names = (*Inputs._fields, *extra)
    given = (*inputs, *law_params.values())
    vals = [_runs_by_axes(n, v) for n, v in zip(names, given, strict=True)]
    try:
        n_runs = np.broadcast_shapes(*(v.shape for v in vals))[0]
    except ValueError:
        shapes = ", ".join(f"{n} {v.shape}" for n, v in zip(names, vals, strict=True))
        raise ValueError(f"analyze_batch: the numbers of runs differ ({shapes})") from None
    vals = [np.broadcast_to(v, (n_runs, 3)) for v in vals]
    p = {k: np.ascontiguousarray(v) for k, v in zip(names, vals, strict=True)}
    inputs = Inputs(**{k: p[k] for k in Inputs._fields})
    cpu = jax.devices("cpu")[0]
    with jax.default_device(cpu):  # the analysis runs on the CPU (its arguments placed there)
        g, c, chi, eig, rad, approx, loops = jax.tree_util.tree_map(
            np.asarray, _analysis_core(law, extra, jax.device_put(p, cpu))
        )
        m = {k: jax.tree_util.tree_map(np.asarray, margins(*nd)) for k, nd in loops.items()}
    return BatchAnalysis(
        law=law,
        inputs=inputs,
        coupling=Coupling(g, c),
        charpoly=chi,
        eig=Eigen(np.real(eig), np.imag(eig)),
        radius_exact=rad,
        approximations={k: Approximation(*v) for k, v in approx.items()},
        margins=LoopMargins(**m),
    )


@disk_jit("analysis.batch", static_argnums=(0, 1))  # a warm process neither traces nor lowers
def _analysis_core(law, extra, p):
    """Everything of ``analyze`` before the margins, as one compiled program per law and batch
    shape (one executable for the persistent cache, where the eager operations were about 60
    small compilations in every process). XLA fuses it, so its values are not the eager ones
    bit for bit: margins, eigenvalues and polynomials within 1e-13 relative on 405 random
    cases of the paper's laws, the approximations' relative errors (differences of nearly
    equal numbers) within 7e-10; each row's value does not depend on the batch: the coupling,
    the characteristic polynomial, its exact roots and radius, the law's approximations with
    their errors (fields of ``Approximation`` in order) and the two loops' (num, den)."""
    learn = {k: p[k] for k in ("gamma", "mu", "lam", "r", "alpha0", "alpha1", "gamma_pe")}
    g, c = coupling_of(law, {**learn, **{k: p[k] for k in extra}, "kp": p["kp"], "ki": p["ki"]})
    chi = characteristic_polynomial(p["kp"], p["ki"], g, c)
    eig = poly_roots(chi)
    rad = exact_radius(eig)
    approx = {}
    for name, (fn, fn_law, _, _) in REGIMES.items():
        if fn_law != law:
            continue
        ap = fn(p["kp"], p["ki"], **_approx_args(law, learn))
        err = relative_errors(ap.roots, eig)
        approx[name] = (ap.kp_bar, ap.ki_bar, ap.radius, jnp.maximum(err[..., 0], err[..., 1]),
                        err[..., 2], jnp.abs(ap.radius - rad) / rad)  # fmt: skip
    loops = {
        "lr": loop_learning_rate(law, p["kp"], p["ki"], **learn, **{k: p[k] for k in extra}),
        "plant": loop_plant_input(p["kp"], p["ki"], g, c),
    }
    return g, c, chi, eig, rad, approx, loops


def _runs_by_axes(name, value) -> np.ndarray:
    """One input as a 2-D (runs, axes) array, by the convention of ``analyze_batch``."""
    v = np.asarray(value, np.float64)
    if v.ndim == 0:
        return v.reshape(1, 1)
    if v.ndim == 2 and v.shape[1] in (1, 3):
        return v
    raise ValueError(
        f"analyze_batch: {name} has shape {v.shape}; give a scalar, (N, 1) (per run), "
        "(1, 3) (per axis) or (N, 3)"
    )


def _approx_args(law, learn):
    if law == "direct":
        keys = ("gamma", "mu", "alpha0", "gamma_pe")
    elif law == "indirect":
        keys = ("lam", "r", "alpha1")
    else:
        keys = ("gamma", "alpha0", "r", "alpha1")
    return {k: learn[k] for k in keys}
