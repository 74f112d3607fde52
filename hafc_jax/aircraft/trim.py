"""Straight-and-level trim of the GTM T2 at an equivalent airspeed and altitude.

NASA's convention (``trimgtm`` with ``struct('eas', V, 'gamma', 0)``): zero sideslip, zero flight
path angle, zero body rates, bank angle free; the unknowns are alpha, phi, elevator, aileron,
rudder and a common throttle for both engines, and the six equations are d/dt[u v w p q r] = 0.
With beta = 0 and gamma = 0 the pitch attitude follows in closed form:
tan(theta) = cos(phi) tan(alpha).
``wings_level=True`` instead fixes phi = 0 and frees beta (theta = alpha).
Where the damage case removes the rudder (cases 1 and 2) the rudder is held at 0 and the remaining
lateral angle (beta, or phi if wings-level) is freed in its place.

The solver is a damped Newton iteration with the Jacobian from forward-mode tangents
(``jax.jvp``; backtracking on the residual norm), written with ``lax.while_loop`` so that trim
jits and vmaps (e.g. over ``damage_case``), inside ``lax.custom_root``: the trim is
differentiable with respect to ``eas_kt`` and ``altitude_ft`` (forward and reverse mode) by the
implicit function theorem at the solution, so the flight condition can be a traced run parameter
(``closed_loop._numbers.traced_condition_numbers``). Damage is fully on (``damage_on = 1``)
for ``damage_case > 0``.

``trim_batch`` trims a whole grid of conditions (arrays of shape (N,)) in one compiled call: the
vmapped while loop runs until the last row stops, every row frozen at its own stopping point, so
each row is the single ``trim`` of its condition; a condition that cannot trim is a row with
``converged = False`` (nothing raises) and leaves its neighbours untouched.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ._one_shot import ONE_SHOT_COMPILER_OPTIONS
from .atmosphere import KT_TO_FPS, atmosphere, tas_from_eas
from .dynamics import state_derivative
from .engines import engine_thrust
from .mass import surfaces_alive
from .state import Controls, GTMState, body_velocity
from .tables import GTMModel

TRIM_TOLERANCE = 1e-8  # max |d/dt [u v w p q r]| for a converged trim (ft/s^2, rad/s^2)
_STOP_TOLERANCE = 1e-12
_BACKTRACK = 2.0 ** -np.arange(12.0)  # NumPy: nothing runs JAX at import
# start throttles (fraction), tried in order: the first whose net thrust (gross minus NASA's ram
# drag) is positive on both engines, so that the Newton Jacobian is not singular in the throttle
# (thrust = max(0, gross - ram drag) has zero slope where it clips: 35% gives no net thrust above
# about 135 kt EAS); where 35% works, as everywhere the tests trimmed before, the start is as it was
_START_THROTTLES = np.array([0.35, 0.5, 0.65, 0.8, 1.0])


class Trim(NamedTuple):
    state: GTMState
    controls: Controls  # surfaces rad [ail, elev, rud], throttle_pct (2,)
    eas_kt: Array
    altitude_ft: Array
    tas: Array  # ft/s
    alpha: Array  # rad
    beta: Array  # rad
    phi: Array  # rad
    theta: Array  # rad
    damage_case: Array  # int
    residual: Array  # (6,) d/dt [u v w p q r] at the trim
    converged: Array  # bool: max |residual| < TRIM_TOLERANCE
    iterations: Array


def _trim_point(z: Array, tas: Array, altitude: Array, wings_level: bool, rudder_free: Array):
    """State and controls for the unknowns z = [alpha, phi (beta if wings-level), ail, elev,
    rudder (or the other lateral angle where the rudder is gone), throttle/100]."""
    alpha = z[0]
    spare = jnp.where(rudder_free, 0.0, z[4])
    if wings_level:
        phi, beta = spare, z[1]
    else:
        phi, beta = z[1], spare
    # gamma = 0: sin(theta) cos(a) cos(b) = cos(theta) (sin(phi) sin(b) + cos(phi) sin(a) cos(b))
    theta = jnp.arctan2(
        jnp.sin(phi) * jnp.sin(beta) + jnp.cos(phi) * jnp.sin(alpha) * jnp.cos(beta),
        jnp.cos(alpha) * jnp.cos(beta),
    )
    zero3 = jnp.zeros(3, dtype=z.dtype)
    state = GTMState(
        uvw=body_velocity(tas, alpha, beta),
        pqr=zero3,
        euler=jnp.stack([phi, theta, jnp.zeros_like(alpha)]),
        position=jnp.stack([jnp.zeros_like(alpha), jnp.zeros_like(alpha), -altitude]),
    )
    surfaces = jnp.stack([z[2], z[3], jnp.where(rudder_free, z[4], 0.0)])
    controls = Controls(surfaces=surfaces, throttle_pct=100.0 * jnp.stack([z[5], z[5]]))
    return state, controls, alpha, beta, phi, theta


def _size(r):
    return jnp.max(jnp.abs(r))


def _newton(f, z0, max_iter: int):
    """The damped Newton iteration on ``f`` from ``z0`` -> (z, (residual, iterations)).

    Each pass of the loop evaluates ``f`` once, as one batch of ``len(_BACKTRACK)`` forward-mode
    evaluations (``jax.jvp``), alternating two phases: at the iterate (the residual and, from the
    first six tangents, the Jacobian, whence the Newton step) and along the step (the backtracking
    candidates, tangents unused). So the program holds one copy of ``f`` and its tangent, not three
    (the start's ``f``, the Jacobian's, the line search's): one trim's lowering and compilation
    8.1-9.2 -> 6.2-6.6 s, by hand (docs/benchmarks.md, "Start-up"). The iterates and the stopping
    rule are those of the plain damped Newton: stop where ``max|f| <= 1e-12``, after ``max_iter``
    steps, or at a non-finite residual; else take the first step length that reduces ``max|f|``,
    else the smallest. (The same iterates to rounding: evaluated in other batch shapes, the
    trims differ from the three-copy program's in the last bits, about 1e-14 relative.)
    """
    n = z0.shape[0]
    m = _BACKTRACK.shape[0]
    if m < n:  # the Jacobian's n tangents ride in the line search's m lanes
        raise ValueError(f"{m} backtracking steps cannot carry the {n} columns of the Jacobian")
    eye = jnp.eye(m, n, dtype=z0.dtype)  # the first n rows: the Jacobian's tangents

    def evaluate(points, tangents):
        return jax.vmap(lambda z, t: jax.jvp(f, (z,), (t,)))(points, tangents)

    def cond(carry):
        return ~carry[-1]

    def body(carry):
        z, r, dz, it, along, _ = carry
        candidates = z[None, :] + _BACKTRACK[:, None] * dz[None, :]
        points = jnp.where(along, candidates, jnp.broadcast_to(z, (m, n)))
        values, slopes = evaluate(points, jnp.where(along, 0.0, eye))
        # at the iterate: its residual, the Jacobian (column j = slopes[j]) and the Newton step
        r_here = values[0]
        stop = (_size(r_here) <= _STOP_TOLERANCE) | (it >= max_iter)
        stop = stop | ~jnp.all(jnp.isfinite(r_here))
        dz_here = jnp.linalg.solve(slopes[:n].T, -r_here)
        # along the step: the first step length that reduces the residual, else the smallest
        sizes = jax.vmap(_size)(values)
        sizes = jnp.where(jnp.isfinite(sizes), sizes, jnp.inf)
        better = sizes < _size(r)
        pick = jnp.where(jnp.any(better), jnp.argmax(better), m - 1)
        z_next = jnp.where(along, candidates[pick], z)
        r_next = jnp.where(along, values[pick], r_here)
        dz_next = jnp.where(along, dz, dz_here)
        it_next = jnp.where(along, it + 1, it)
        done = ~along & stop
        return z_next, r_next, dz_next, it_next, ~along & ~stop, done

    r0 = jnp.zeros(n, dtype=z0.dtype)
    init = (z0, r0, jnp.zeros_like(z0), jnp.asarray(0), jnp.asarray(False), jnp.asarray(False))
    z, r, _, it, _, _ = jax.lax.while_loop(cond, body, init)
    return z, (r, it.astype(z.dtype))  # a float: custom_root's aux fails on integers


def _linear_solve(g, y):
    """The tangent system of the implicit function theorem: ``(dg/dy)^-1 y``."""
    return jnp.linalg.solve(jax.jacfwd(g)(y), y)


def _start_throttle(gtm: GTMModel, tas: Array, altitude: Array) -> Array:
    """The first of ``_START_THROTTLES`` with positive net thrust on both engines."""
    atm = atmosphere(altitude)
    qbar = 0.5 * atm.density * tas * tas
    starts = jnp.asarray(_START_THROTTLES)
    net = jax.vmap(
        lambda c: engine_thrust(100.0 * jnp.stack([c, c]), atm.pressure, qbar, gtm.airframe)
    )(starts)
    positive = jnp.all(net > 0.0, axis=1)
    return starts[jnp.where(jnp.any(positive), jnp.argmax(positive), starts.shape[0] - 1)]


def _trim(
    gtm: GTMModel,
    eas_kt: Array,
    altitude_ft: Array,
    damage_case: Array = 0,
    wings_level: bool = False,
    max_iter: int = 60,
) -> Trim:
    """Trim straight and level at ``eas_kt`` (knots EAS) and ``altitude_ft``.

    Returns a :class:`Trim`; check ``converged`` (errors are data: nothing raises under jit).
    """
    eas_kt = jnp.asarray(eas_kt, dtype=jnp.float64)
    altitude = jnp.asarray(altitude_ft, dtype=jnp.float64)
    k = jnp.asarray(damage_case, dtype=jnp.int32)
    on = (k > 0).astype(jnp.float64)
    tas = tas_from_eas(eas_kt * KT_TO_FPS, atmosphere(altitude).density)
    rudder_free = jnp.sum(surfaces_alive(gtm, k, on)[2:4]) > 0.0
    point = partial(
        _trim_point, tas=tas, altitude=altitude, wings_level=wings_level, rudder_free=rudder_free
    )

    def residual(z):
        state, controls, *_ = point(z)
        xdot = state_derivative(gtm, state, controls, k, on)
        return jnp.concatenate([xdot.uvw, xdot.pqr])

    newton = partial(_newton, max_iter=max_iter)
    z0 = jnp.stack([jnp.deg2rad(4.0), 0.0, 0.0, 0.0, 0.0, _start_throttle(gtm, tas, altitude)])
    # derivatives with respect to the condition (eas_kt, altitude_ft) by the implicit function
    # theorem at the solution (dz = -(dr/dz)^-1 dr/dcondition), not through the iterations
    z, (r, iterations) = jax.lax.custom_root(residual, z0, newton, _linear_solve, has_aux=True)
    it = iterations.astype(jnp.asarray(0).dtype)
    state, controls, alpha, beta, phi, theta = point(z)
    return Trim(
        state=state,
        controls=controls,
        eas_kt=eas_kt,
        altitude_ft=altitude,
        tas=tas,
        alpha=alpha,
        beta=beta,
        phi=phi,
        theta=theta,
        damage_case=k,
        residual=r,
        converged=(_size(r) < TRIM_TOLERANCE) & jnp.all(jnp.isfinite(r)),
        iterations=it,
    )


# the trim unjitted, for use inside a trace (jit's compiler options cannot be given to a nested
# jit): the condition traced (closed_loop._numbers.traced_condition_numbers)
trim_traced = _trim

trim = partial(
    jax.jit,
    static_argnames=("wings_level", "max_iter"),
    compiler_options=ONE_SHOT_COMPILER_OPTIONS,
)(_trim)


def trim_batch(
    gtm: GTMModel,
    eas_kt: Array,
    altitude_ft: Array,
    damage_case: Array = 0,
    wings_level: bool = False,
    max_iter: int = 60,
) -> Trim:
    """:func:`trim` of N conditions in one compiled call; every leaf of the result gains a
    leading axis N.

    ``eas_kt``, ``altitude_ft`` and ``damage_case`` are arrays of shape (N,) (or broadcast to
    it; a scalar serves every row). One compilation serves every batch of the same N (the
    broadcast happens before the compiled call). A row that cannot trim has
    ``converged = False``; the other rows are what ``trim`` gives for them.
    """
    eas = np.asarray(eas_kt, dtype=np.float64)
    alt = np.asarray(altitude_ft, dtype=np.float64)
    case = np.asarray(damage_case, dtype=np.int32)
    eas, alt, case = np.broadcast_arrays(eas, alt, case)
    if eas.ndim != 1:
        raise ValueError(f"trim_batch wants conditions of shape (N,), got {eas.shape}")
    return _trim_batch(gtm, eas, alt, case, wings_level=wings_level, max_iter=max_iter)


@partial(
    jax.jit,
    static_argnames=("wings_level", "max_iter"),
    compiler_options=ONE_SHOT_COMPILER_OPTIONS,
)
def _trim_batch(gtm, eas, alt, case, wings_level, max_iter):
    def one(e, a, k):
        return _trim(gtm, e, a, k, wings_level=wings_level, max_iter=max_iter)

    return jax.vmap(one)(eas, alt, case)
