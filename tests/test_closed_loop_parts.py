"""Unit tests of the loop's parts (issue 17 item 8): the RK4 integrator (closed_loop/_rk4.py) and
the transport-delay line (closed_loop/_delay.py), each against a closed form, without the loop."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import hafc_jax
from hafc_jax.closed_loop._delay import delayed_command, push
from hafc_jax.closed_loop._rk4 import axpy, rk4_increment

hafc_jax.enable_x64()


def _step(f, z, t, dt):
    """One RK4 step of an ``f(z, t) -> dz`` through rk4_increment (signals: z itself)."""

    def g(zs, ts, extra, first):
        return f(zs, ts), (zs, ts), extra

    incr, k1, s1 = rk4_increment(g, z, t, dt, (jnp.zeros_like(z), 0.0), jnp.zeros(()))
    return axpy(z, dt, incr), k1, s1


def test_one_step_on_a_linear_system_is_the_fourth_order_taylor_polynomial():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 4))
    z0 = rng.normal(size=4)
    h = 0.1
    z1, k1, s1 = _step(lambda z, t: jnp.asarray(A) @ z, jnp.asarray(z0), 0.3, h)
    hA = h * A
    P = np.eye(4) + hA + hA @ hA / 2 + hA @ hA @ hA / 6 + hA @ hA @ hA @ hA / 24
    np.testing.assert_allclose(z1, P @ z0, rtol=1e-14, atol=1e-15)
    # the first stage: its derivative and its signals are those at (z_k, t_k)
    np.testing.assert_allclose(k1, A @ z0, rtol=1e-14)
    np.testing.assert_array_equal(s1[0], z0)
    assert float(s1[1]) == 0.3


def test_rk4_is_exact_for_a_cubic_in_time_and_fourth_order_globally():
    # z' = t^3: Simpson's rule inside RK4 is exact for cubics
    z1, _, _ = _step(lambda z, t: t**3 * jnp.ones_like(z), jnp.zeros(1), 0.7, 0.25)
    assert float(z1[0]) == pytest.approx((0.95**4 - 0.7**4) / 4, rel=1e-14)

    def solve(n):
        z, h = jnp.ones(1), 1.0 / n
        for k in range(n):
            z, _, _ = _step(lambda z, t: -z, z, k * h, h)
        return float(abs(z[0] - np.exp(-1.0)))

    e1, e2 = solve(8), solve(16)
    assert 15.0 < e1 / e2 < 17.0  # halving h divides the global error by 2^4


def test_the_first_stage_sets_the_value_the_later_stages_read():
    def g(zs, ts, extra, first):
        out = jnp.where(first, ts * 10.0, -1.0)  # only the first stage's is kept
        return extra * jnp.ones_like(zs), (zs,), out

    incr, _, _ = rk4_increment(g, jnp.zeros(1), 2.0, 0.5, (jnp.zeros(1),), jnp.zeros(()))
    # stage 1 reads the initial extra 0; stages 2-4 read 20 (set by stage 1 at t = 2)
    assert float(incr[0]) == pytest.approx((0.0 + 2 * 20.0 + 2 * 20.0 + 20.0) / 6.0, rel=1e-15)


DT = 0.01


def _ramp(t):
    """A command linear in time on each axis: linear interpolation reproduces it exactly."""
    return jnp.stack([1.0 + 2.0 * t, -0.5 * t, 3.0 - t])


@pytest.mark.parametrize("delay", [0.0, 0.003, 0.01, 0.0237, 0.05, 0.0899])
@pytest.mark.parametrize("since", [0.0, 0.004, 0.01])
def test_the_delay_line_is_exact_on_a_ramp(delay, since):
    t_k, n = 1.0, 9
    buffer = jnp.stack([_ramp(t_k - j * DT) for j in range(1, n + 1)])  # newest first
    s = t_k + since
    got = delayed_command(_ramp(s), jnp.asarray(since), _ramp(t_k), buffer, jnp.asarray(delay), DT)
    np.testing.assert_allclose(got, _ramp(s - delay), rtol=1e-13, atol=1e-13)
    if delay == 0.0:
        np.testing.assert_array_equal(got, _ramp(s))  # no delay is the command itself


def test_a_delay_beyond_the_buffer_holds_its_oldest_value_and_push_is_newest_first():
    buffer = jnp.stack([_ramp(1.0 - j * DT) for j in range(1, 5)])
    got = delayed_command(_ramp(1.0), jnp.asarray(0.0), _ramp(1.0), buffer, jnp.asarray(1.0), DT)
    np.testing.assert_array_equal(got, buffer[-1])
    pushed = push(buffer, _ramp(1.0))
    np.testing.assert_array_equal(pushed[0], _ramp(1.0))
    np.testing.assert_array_equal(pushed[1:], buffer[:-1])
