"""The flight condition as a traced run parameter (issue 17 item 3): the trim solved inside the
trace, differentiated by the implicit function theorem (``aircraft.trim``'s ``lax.custom_root``),
checked against central differences of separately trimmed runs (the cached host-side path)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.aircraft import load_gtm, trim
from hafc_jax.aircraft._one_shot import ONE_SHOT_COMPILER_OPTIONS
from hafc_jax.aircraft.trim import trim_traced
from hafc_jax.closed_loop import ConfigError, default_params, load_config, simulate

E0, A0 = 100.0, 800.0  # kt EAS, ft: the paper's condition
SHORT = {"duration_s": 2.0}  # the doublet starts at 1 s: one second of it


def one_shot(f):
    """``jax.jit`` at XLA's lowest optimisation level: compiled in a fraction of the time, for
    functions run a few times (the values are the same arithmetic)."""
    return jax.jit(f, compiler_options=ONE_SHOT_COMPILER_OPTIONS)


def _trim_outputs(tr):
    return jnp.stack([tr.alpha, tr.phi, *tr.controls.surfaces, tr.controls.throttle_pct[0]])


def test_the_trim_derivatives_are_the_central_differences():
    """d(alpha, phi, surfaces, throttle)/d(EAS, altitude) by ``jacfwd`` and by ``grad`` of the
    traced trim (damage case 4) against central differences of the compiled ``trim`` (h = 1e-3
    kt, 1 ft)."""
    gtm, case = load_gtm(), 4

    def outputs(e, a):
        return _trim_outputs(trim_traced(gtm, e, a, case))

    d_e, d_a = one_shot(jax.jacfwd(outputs, argnums=(0, 1)))(E0, A0)
    fd_e = (_trim_outputs(trim(gtm, E0 + 1e-3, A0, case))
            - _trim_outputs(trim(gtm, E0 - 1e-3, A0, case))) / 2e-3  # fmt: skip
    fd_a = (_trim_outputs(trim(gtm, E0, A0 + 1.0, case))
            - _trim_outputs(trim(gtm, E0, A0 - 1.0, case))) / 2.0  # fmt: skip
    scale_e, scale_a = np.max(np.abs(fd_e)), np.max(np.abs(fd_a))
    np.testing.assert_allclose(d_e, fd_e, rtol=1e-5, atol=1e-6 * scale_e)
    np.testing.assert_allclose(d_a, fd_a, rtol=1e-5, atol=1e-6 * scale_a)
    g = one_shot(jax.grad(lambda e: outputs(e, A0)[0]))(E0)  # reverse mode: the same
    np.testing.assert_allclose(g, d_e[0], rtol=1e-12)
    assert bool(trim(gtm, E0, A0, case).converged)


def test_pitch_ise_derivatives_through_the_trim_are_the_central_differences():
    """d(pitch ISE)/d(EAS) and d/d(altitude) on the damaged GTM (case 4, 2 s): one jitted
    ``jacfwd`` with the condition traced, against central differences of runs trimmed
    separately on the host (h = 0.002 kt, 0.5 ft: ISE(EAS) has kinks where the trajectory
    crosses a table breakpoint, 90 kt has one within 0.05 kt, so the step is small and the
    point 100 kt, where h = 0.002 and 0.01 agree within 0.4%)."""
    cfg = load_config("configs/gtm_damaged_wing.toml", SHORT, parse_strings=False)

    def ise(e, a):
        return simulate(cfg, default_params(cfg, eas_kt=e, altitude_ft=a)).metrics.ise[1]

    def ise_twice(e, a):  # the traced run's value comes back as the aux: one compilation
        v = ise(e, a)
        return v, v

    (d_e, d_a), traced = one_shot(jax.jacfwd(ise_twice, argnums=(0, 1), has_aux=True))(E0, A0)
    fd_e = (ise(E0 + 2e-3, A0) - ise(E0 - 2e-3, A0)) / 4e-3
    fd_a = (ise(E0, A0 + 0.5) - ise(E0, A0 - 0.5)) / 1.0
    assert abs(float(fd_e)) > 1e-7 and abs(float(fd_a)) > 1e-10  # both sensitivities present
    np.testing.assert_allclose(d_e, fd_e, rtol=1e-5)
    np.testing.assert_allclose(d_a, fd_a, rtol=1e-5)
    # the run of the traced trim is the cached one's, to rounding
    np.testing.assert_allclose(traced, ise(E0, A0), rtol=1e-12)


def test_a_learning_rate_traced_with_the_defaults_built_in_the_trace():
    """The function of issue 17 item 3, which stopped with "eas_kt, altitude_ft and damage_case
    set the trim and cannot be traced" (the defaults built inside the trace were tracers), runs
    under ``jax.jit``; its derivative against central differences in log Gamma (linear GTM)."""
    cfg = load_config("configs/linear_damaged_wing.toml", SHORT, parse_strings=False)

    def ise(lg):
        return simulate(cfg, default_params(cfg, gamma=jnp.exp(lg))).metrics.ise[1]

    lg = float(np.log(1e3))
    d = jax.jit(jax.jacfwd(ise))(lg)
    fd = (ise(lg + 1e-4) - ise(lg - 1e-4)) / 2e-4
    assert abs(float(fd)) > 0
    np.testing.assert_allclose(d, fd, rtol=1e-5)


def test_a_traced_damage_case_is_one_line():
    cfg = load_config("configs/linear_damaged_wing.toml", SHORT, parse_strings=False)

    def ise(k):
        return simulate(cfg, default_params(cfg, damage_case=k)).metrics.ise[1]

    with pytest.raises(ConfigError, match="damage_case picks the damaged aircraft") as e:
        jax.jit(ise)(4)
    assert "\n" not in str(e.value)
