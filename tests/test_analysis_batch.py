"""analyze_batch: flat real arrays, consistent with the transition matrix."""

import numpy as np
import pytest

from hafc_jax.analysis import Inputs, analyze_batch


@pytest.mark.parametrize("law", ["direct", "indirect", "hybrid_rls"])
def test_analyze_batch_flat_real_and_consistent(law):
    n = 7
    gam = np.logspace(-1, 4, n)[:, None]
    kp, ki = np.array([[2.0, 2.5, 1.5]]), np.array([[2.0, 2.0, 1.0]])
    a0, a1 = np.full((n, 3), 0.8), np.full((n, 3), 1.2)
    out = analyze_batch(Inputs(kp, ki, gam, 0.1, gam * 10, 50.0, a0, a1, 0.5), law)
    for k, v in out.items():
        assert isinstance(v, np.ndarray) and v.shape[0] == n, k
        assert not np.iscomplexobj(v), k
    assert out["eig_real"].shape == (n, 3, 3)
    kp, ki, g, c = out["kp"], out["ki"], out["g"], out["c"]
    p12, p22 = 0.5 / ki, 0.5 * (1 + 1 / ki) / kp
    for i in range(n):
        for ax in range(3):
            a = np.array([[0, 1, 0], [-ki[i, ax], -kp[i, ax], 1],
                          [-g[i, ax] * p12[i, ax], -g[i, ax] * p22[i, ax], -c[i, ax]]])  # fmt: skip
            ref = np.sort_complex(np.linalg.eigvals(a))
            got = np.sort_complex(out["eig_real"][i, ax] + 1j * out["eig_imag"][i, ax])
            np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-9)
    assert np.isin(out["lr_closed_loop_stable"], [0, 1]).all()


@pytest.mark.parametrize("n", [3, 7])
def test_one_dimensional_inputs_are_refused_whatever_their_length(n):
    # A 1-D (3,) used to be read as one run with three axes, other lengths as N runs.
    with pytest.raises(ValueError, match=rf"kp has shape \({n},\); give a scalar, \(N, 1\)"):
        analyze_batch(Inputs(np.full(n, 2.0), 2.0, 10.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.5), "direct")
    with pytest.raises(ValueError, match="gamma has shape"):
        analyze_batch(Inputs(2.0, 2.0, np.full(n, 10.0), 0.0, 0.0, 0.0, 1.0, 1.0, 0.5), "direct")


def test_other_shapes_are_refused_and_run_counts_must_agree():
    with pytest.raises(ValueError, match=r"alpha0 has shape \(4, 2\)"):
        analyze_batch(Inputs(2.0, 2.0, 10.0, 0.0, 0.0, 0.0, np.ones((4, 2)), 1.0, 0.5), "direct")
    with pytest.raises(ValueError, match="the numbers of runs differ"):
        analyze_batch(
            Inputs(2.0, 2.0, np.ones((4, 1)), 0.0, 0.0, 0.0, np.ones((5, 3)), 1.0, 0.5), "direct"
        )


def test_per_run_and_per_axis_inputs_mean_what_they_say():
    # gamma (2, 1) per run, kp (1, 3) per axis: run i, axis j is the single run with gamma[i]
    # and kp[j] (batched equals single).
    gam = np.array([[1.0], [1e3]])
    kp = np.array([[2.0, 3.0, 4.0]])
    out = analyze_batch(Inputs(kp, 2.5, gam, 0.0, 0.0, 0.0, 0.8, 1.0, 0.5), "direct")
    assert out["eig_real"].shape == (2, 3, 3)
    for i in range(2):
        for j in range(3):
            one = analyze_batch(
                Inputs(kp[0, j], 2.5, gam[i, 0], 0.0, 0.0, 0.0, 0.8, 1.0, 0.5), "direct"
            )
            assert one["eig_real"].shape == (1, 3, 3)  # a scalar is every axis of one run
            for k in ("eig_real", "eig_imag", "lr_phase_margin_deg"):
                np.testing.assert_allclose(out[k][i, j], one[k][0, 0], rtol=1e-12)
