"""Real roots ``x >= 0`` of small real polynomials, batched, without an eigensolver.

Everything here works on *columns*: a polynomial is a Python list of its coefficients
(highest power first), each an array of the batch shape, so every operation is elementwise
over the batch and XLA fuses the whole computation into a few vectorised loops (the batch is
the minor axis; no sort, gather or LAPACK call per system). The degree is static (the list
length); leading zero coefficients (a lower degree) are allowed.

Method (``nonnegative_roots``), for ``p`` of degree ``<= n``:

1. exact zero roots: trailing zero coefficients are counted and divided out (``x = 0`` with
   that multiplicity, exactly as LAPACK's balancing isolates them from a companion matrix);
2. all roots lie in ``|x| <= B`` (Fujiwara's bound on the deflated polynomial);
3. derivative cascade: the roots of ``p^(n-1)`` (linear) in ``(-1e-6 B, B)`` split that range
   into intervals on which ``p^(n-2)`` is monotone, so each holds at most one root, found by a
   sign test and a safeguarded Newton iteration (Newton inside the bracket, bisection
   otherwise): from the closed-form root inside the interval (quadratic formula, or the
   trigonometric/Cardano cubic) for 3 steps where the polynomial has degree 2 or 3, else from
   the regula-falsi point for ``12 + 4 n`` steps. Those roots split the range for ``p^(n-3)``,
   and so on down to ``p``; the roots come out in ascending order. (The range starts just below
   0 so that the tangency test below sees a critical point just below 0.)

The result is the set of *crossing* positive roots. A companion eigensolver (what
python-control's ``numpy.roots`` uses) can disagree about which roots are exactly real only
where the polynomial nearly touches zero: at a (near-)multiple root or a tangency (a complex
pair close to the positive axis), or at a root near ``x = 0`` whose sign rounding decides.
Those systems are reported in ``ambiguous``, with any whose iteration did not converge to the
rounding level, so the caller can recompute them with the eigensolver (``margins`` does).
"""

import jax
import jax.numpy as jnp

_EPS = 2.220446049250313e-16
# |p(c)| <= _TANGENT * sum|a_k| c^k at a critical point c: a near-multiple root or a complex
# pair within about sqrt(_TANGENT) (relative) of the positive axis, where whether the
# eigensolver's roots are exactly real depends on rounding.
_TANGENT = 1e-9
# a root within _NEAR_ZERO * B of x = 0: its sign (and the eigensolver's, whose error is
# about eps B) is rounding.
_NEAR_ZERO = 1e-13
# the search starts at -_BELOW * B, so that the tangency test also sees the critical points
# just below 0 (a near-double root straddling 0)
_BELOW = 1e-6
# the final iterate must satisfy |p(x)| <= _RESIDUAL * eps * sum|a_k| x^k (converged).
_RESIDUAL = 64.0
# safeguarded Newton steps from a closed-form start (quadratic and cubic levels)
_POLISH = 3
_UNROLL = 0  # loops of at most this many steps are unrolled (0: none; unrolled, XLA
# recomputes the fused iterates and runs 5x slower)


def horner(cs, x):
    out = jnp.zeros_like(x) + cs[0]
    for c in cs[1:]:
        out = out * x + c
    return out


def horner_d(cs, x):
    """``p(x)`` and ``p'(x)``."""
    f = jnp.zeros_like(x) + cs[0]
    d = jnp.zeros_like(x)
    for c in cs[1:]:
        d = d * x + f
        f = f * x + c
    return f, d


def derivative(cs):
    n = len(cs) - 1
    return [c * (n - i) for i, c in enumerate(cs[:-1])]


def _transposition_sort(xs, carry, swap_of):
    """Odd-even transposition network over a list of columns: neighbours ``a, b`` swap where
    ``swap_of(a, b)``; ``carry`` lists are permuted alongside. Stable for a strict order."""
    xs = list(xs)
    carry = [list(c) for c in carry]
    n = len(xs)
    for r in range(n):
        for i in range(r % 2, n - 1, 2):
            a, b = xs[i], xs[i + 1]
            swap = swap_of(a, b)
            xs[i], xs[i + 1] = jnp.where(swap, b, a), jnp.where(swap, a, b)
            for c in carry:
                u, v = c[i], c[i + 1]
                c[i], c[i + 1] = jnp.where(swap, v, u), jnp.where(swap, u, v)
    return (xs, *carry) if carry else xs


def nan_last(xs, *carry):
    """Stable partition of a list of columns: nan entries moved to the end; ``carry`` lists
    are permuted alongside."""
    return _transposition_sort(xs, carry, lambda a, b: jnp.isnan(a) & ~jnp.isnan(b))


def sort_ascending(xs, *carry):
    """Stable ascending sort of columns, nan last."""
    return _transposition_sort(xs, carry, lambda a, b: (a > b) | (jnp.isnan(a) & ~jnp.isnan(b)))


def leading(cs):
    """Index and value of the first nonzero coefficient (index ``len(cs)`` if all zero)."""
    n = len(cs)
    idx = jnp.full(jnp.shape(cs[0]), n)
    val = jnp.zeros_like(cs[0])
    for i in range(n - 1, -1, -1):
        nz = cs[i] != 0
        idx = jnp.where(nz, i, idx)
        val = jnp.where(nz, cs[i], val)
    return idx, val


def root_bound(cs):
    """Fujiwara's bound ``B >= |z|`` on every root (``2 max |a_k / a_lead|^(1/k)``), 0 for a
    constant or zero polynomial."""
    n = len(cs) - 1
    lead_i, lead_v = leading(cs)
    safe = jnp.where(lead_v == 0, 1.0, lead_v)
    b = jnp.zeros_like(cs[0])
    for k in range(1, n + 1):
        # the coefficient k places after position i contributes |a/lead|^(1/(k-i))
        gap = k - lead_i
        r = jnp.abs(cs[k] / safe)
        ok = (gap > 0) & (r > 0)
        term = jnp.exp(jnp.log(jnp.where(ok, r, 1.0)) / jnp.where(gap > 0, gap, 1))
        b = jnp.maximum(b, jnp.where(ok, term, 0.0))
    return 2.0 * b


def _deflate_zeros(cs):
    """Divide out trailing zero coefficients: ``(deflated, zero_count)``."""
    cs = list(cs)
    n = len(cs) - 1
    any_nz = jnp.zeros(jnp.shape(cs[0]), bool)
    for c in cs:
        any_nz = any_nz | (c != 0)
    count = jnp.zeros(jnp.shape(cs[0]), jnp.int32)
    zero = jnp.zeros_like(cs[0])
    for _ in range(n):
        shift = (cs[-1] == 0) & any_nz
        cs = [jnp.where(shift, prev, c) for prev, c in zip([zero] + cs[:-1], cs, strict=True)]
        count = count + shift.astype(jnp.int32)
    return cs, count


def _bracketed_newton(cs, lo, hi, f_lo, x0, steps):
    """The root of ``p`` (monotone on ``[lo, hi]``, sign change) by safeguarded Newton from
    ``x0``: Newton while it stays inside the shrinking bracket, bisection otherwise. ``lo``,
    ``hi`` stack every interval of a level; one rolled loop (compile time stays small)."""
    s_lo = f_lo > 0

    def body(_, state):
        x, lo, hi = state
        f, d = horner_d(cs, x)
        same = (f > 0) == s_lo
        lo = jnp.where(same, x, lo)
        hi = jnp.where(same, hi, x)
        xn = x - f / jnp.where(d == 0, 1.0, d)
        ok = (xn >= lo) & (xn <= hi) & (d != 0)
        x = jnp.where(f == 0, x, jnp.where(ok, xn, 0.5 * (lo + hi)))
        return x, lo, hi

    x, _, _ = jax.lax.fori_loop(0, steps, body, (x0, lo, hi), unroll=steps <= _UNROLL)
    return x


def _quadratic_real(a, b, c):
    """Real roots of ``a x^2 + b x + c`` (nan where complex or absent), stable formula."""
    disc = b * b - 4.0 * a * c
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    qq = -0.5 * (b + jnp.where(b >= 0, sq, -sq))
    real = (disc >= 0) & (a != 0)
    r1 = jnp.where(real & (a != 0), qq / jnp.where(a == 0, 1.0, a), jnp.nan)
    r2 = jnp.where(real & (qq != 0), c / jnp.where(qq == 0, 1.0, qq), jnp.nan)
    lin = jnp.where((a == 0) & (b != 0), -c / jnp.where(b == 0, 1.0, b), jnp.nan)
    return [jnp.where(a == 0, lin, r1), r2]


def _cubic_real(a, b, c, d):
    """Real roots of ``a x^3 + b x^2 + c x + d`` (nan where complex), closed form
    (trigonometric for three real roots, Cardano for one): starting points only."""
    safe = jnp.where(a == 0, 1.0, a)
    bb, cc, dd = b / safe, c / safe, d / safe
    p = cc - bb * bb / 3.0
    q = 2.0 * bb**3 / 27.0 - bb * cc / 3.0 + dd
    disc = (0.5 * q) ** 2 + (p / 3.0) ** 3
    three = disc < 0  # then p < 0
    ps = jnp.where(three, p, -1.0)
    m = 2.0 * jnp.sqrt(-ps / 3.0)
    arg = jnp.clip(3.0 * q / (ps * m), -1.0, 1.0)
    theta = jnp.arccos(arg) / 3.0  # in [0, pi/3]
    ct = jnp.cos(theta)
    st = jnp.sqrt(jnp.maximum(1.0 - ct * ct, 0.0))
    # cos(theta - 2 pi k / 3) by the angle sum (one cosine, not three)
    rot = [(1.0, 0.0), (-0.5, 0.8660254037844386), (-0.5, -0.8660254037844386)]
    trig = [m * (ct * cr + st * sr) - bb / 3.0 for cr, sr in rot]
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    u = jnp.cbrt(-0.5 * q - jnp.where(q >= 0, sq, -sq))
    one = jnp.where(u == 0, 0.0, u - p / (3.0 * jnp.where(u == 0, 1.0, u))) - bb / 3.0
    cub = [jnp.where(three, trig[0], one)] + [jnp.where(three, t, jnp.nan) for t in trig[1:]]
    quad = _quadratic_real(b, c, d) + [jnp.full_like(a, jnp.nan)]
    return [jnp.where(a == 0, qd, cu) for qd, cu in zip(quad, cub, strict=True)]


def _in_range(xs, start, bound):
    """The roots in ``(start, bound)``, ascending, as cascade endpoints: the others become
    ``start`` (placed first) with ``found`` False, so the list stays nondecreasing."""
    ok = [jnp.isfinite(x) & (x > start) & (x < bound) for x in xs]
    vals = [jnp.where(o, x, -jnp.inf) for x, o in zip(xs, ok, strict=True)]
    vals, ok = sort_ascending(vals, ok)
    return [jnp.where(o, v, start) for v, o in zip(vals, ok, strict=True)], ok


def _closed_form(cs):
    """Approximate real roots of a polynomial of length <= 4 (for starting points)."""
    if len(cs) == 3:
        return _quadratic_real(*cs)
    if len(cs) == 4:
        return _cubic_real(*cs)
    return []


def _roots_in(cs, ends, steps, guesses=()):
    """Roots of ``cs`` in the intervals between consecutive ``ends`` (nondecreasing columns),
    one per interval where the sign changes, else that interval's left end (as a placeholder)
    with ``found`` False. An interval starts from a ``guesses`` entry inside it, if any, else
    from its midpoint."""
    fe = [horner(cs, e) for e in ends]
    lo, hi = jnp.stack(ends[:-1]), jnp.stack(ends[1:])
    f_lo, f_hi = jnp.stack(fe[:-1]), jnp.stack(fe[1:])
    has = ((f_lo > 0) != (f_hi > 0)) & (hi > lo)
    # regula falsi from the bracket (free: both ends are evaluated), else a guess inside
    span = jnp.where(f_hi != f_lo, f_hi - f_lo, 1.0)
    x0 = jnp.clip(lo - f_lo * (hi - lo) / span, lo, hi)
    for g in guesses:
        x0 = jnp.where((g > lo) & (g < hi), g, x0)
    x = _bracketed_newton(cs, lo, jnp.where(has, hi, lo + 1.0), f_lo, x0, steps)
    x = jnp.where(has, x, lo)
    return list(x), list(has)


def nonnegative_roots(cs, strict, steps=None, polish=None):
    """Real roots ``x > 0`` (``strict``) or ``x >= 0`` of ``p`` (list of ``n + 1`` columns).

    Returns ``(roots, ambiguous)``: ``roots`` a list of ``n`` columns, ascending, nan-padded
    (``x = 0`` repeated by its multiplicity when not strict); ``ambiguous`` True where an
    eigensolver could classify a root differently or the iteration did not converge (see the
    module docstring). ``steps``: Newton/bisection steps per interval (default by degree);
    ``polish``: the steps from a closed-form start (levels of degree 2 and 3).
    """
    n = len(cs) - 1
    shape = jnp.shape(cs[0])
    if n == 0:
        return [], jnp.zeros(shape, bool)
    if steps is None:
        steps = 12 + 4 * n
    if polish is None:
        polish = _POLISH
    r, n_zero = _deflate_zeros(cs)
    bound = root_bound(r)
    ambiguous = jnp.zeros(shape, bool)
    # the derivative cascade: levels[j] is the j-th derivative (levels[0] = r)
    levels = [r]
    for _ in range(n - 1):
        levels.append(derivative(levels[-1]))
    start = -_BELOW * bound
    a, b = levels[n - 1]  # linear
    lin = -b / jnp.where(a == 0, 1.0, a)
    has = (a != 0) & (lin > start) & (lin < bound)
    crit, found = [jnp.where(has, lin, start)], [has]
    for j in range(n - 2, -1, -1):
        ends = [start, *crit, bound]
        if j == 0:  # tangency test at the critical points of r: |r(c)| small
            s_abs = [jnp.abs(c) for c in levels[0]]
            for c, f in zip(crit, found, strict=True):
                near = jnp.abs(horner(levels[0], c)) <= _TANGENT * horner(s_abs, jnp.abs(c))
                ambiguous = ambiguous | (f & near)
        if j > 0 and len(levels[j]) == 3:
            # critical points from the quadratic formula as they are: one that is off by
            # rounding still separates the roots of r unless a root lies that close to it,
            # which the tangency test flags
            crit, found = _in_range(_quadratic_real(*levels[j]), start, bound)
            continue
        guesses = _closed_form(levels[j])
        crit, found = _roots_in(levels[j], ends, polish if guesses else steps, guesses)
        # converged to the rounding level of the evaluation? (at every level: a critical
        # point that is off can hide a pair of roots)
        s_abs = [jnp.abs(c) for c in levels[j]]
        for x, f in zip(crit, found, strict=True):
            res = jnp.abs(horner(levels[j], x))
            ambiguous = ambiguous | (f & (res > _RESIDUAL * _EPS * horner(s_abs, jnp.abs(x))))
    # a root this close to 0 has the sign rounding gives it
    for x, f in zip(crit, found, strict=True):
        ambiguous = ambiguous | (f & (jnp.abs(x) <= _NEAR_ZERO * bound))
    found = [f & (x > 0) for x, f in zip(crit, found, strict=True)]
    roots = [jnp.where(f, x, jnp.nan) for x, f in zip(crit, found, strict=True)]
    if strict:
        return nan_last(roots), ambiguous
    zeros = [jnp.where(k < n_zero, 0.0, jnp.nan) for k in range(n)]
    return nan_last(zeros + roots)[:n], ambiguous
