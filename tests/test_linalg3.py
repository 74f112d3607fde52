"""The closed-form 3 x 3 solve against LAPACK (numpy.linalg.solve), and the shared-breakpoint
check of the aero tables."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.aircraft.tables import DATA_DIR, check_shared_breakpoints
from hafc_jax.linalg3 import solve3


def test_solve3_equals_lapack_on_random_and_inertia_like_systems():
    rng = np.random.default_rng(7)
    a = rng.normal(size=(500, 3, 3))
    a[:100] = a[:100] @ np.swapaxes(a[:100], -1, -2) + 0.1 * np.eye(3)  # SPD, as B^T B + f^2 I
    a[100] = [[1.0, 0.0, -0.1], [0.0, 2.0, 0.0], [-0.1, 0.0, 3.0]]  # an inertia tensor's shape
    b = rng.normal(size=(500, 3))
    ref = np.linalg.solve(a, b[..., None])[..., 0]
    got = np.asarray(jax.jit(solve3)(jnp.asarray(a), jnp.asarray(b)))
    cond = np.linalg.cond(a)
    err = np.max(np.abs(got - ref), axis=-1) / np.max(np.abs(ref), axis=-1)
    assert np.all(err <= 1e-14 * np.maximum(cond, 1.0)), float(np.max(err / cond))


def test_solve3_derivative_matches_finite_differences():
    a = jnp.asarray([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
    b = jnp.asarray([1.0, -2.0, 0.5])
    da = jnp.asarray([[0.3, -0.1, 0.2], [0.0, 0.5, 0.1], [-0.2, 0.1, 0.4]])
    _, tangent = jax.jvp(lambda m: solve3(m, b), (a,), (da,))
    h = 1e-6
    fd = (np.linalg.solve(a + h * da, b) - np.linalg.solve(a - h * da, b)) / (2 * h)
    np.testing.assert_allclose(np.asarray(tangent), fd, rtol=1e-8)


def test_changed_breakpoints_are_refused():
    with np.load(DATA_DIR / "aero_tables.npz") as npz:
        data = dict(npz)
    check_shared_breakpoints(data)  # NASA's data: the shared grids are identical
    data["dC6_rud.alpha"] = data["dC6_rud.alpha"] + 1e-9
    with pytest.raises(ValueError, match="dC6_rud.alpha differs from C6_bas.alpha"):
        check_shared_breakpoints(data)
