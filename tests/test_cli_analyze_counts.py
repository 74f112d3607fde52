"""`hafc analyze`'s stability count: a learning rate of 0 leaves an eigenvalue at s = 0
(the frozen adaptive state), marginal, not unstable; a root in the open right half-plane is."""

import numpy as np

from hafc_jax.analysis import Inputs, analyze
from hafc_jax.cli._analyze import stability_counts


def test_gamma_zero_is_marginal_not_unstable():
    # direct law, Kp = 12, Ki = 36: Gamma = 0 gives (s^2 + kp s + ki) s, roots -6, -6, 0
    gamma = np.array([[0.0], [100.0]])
    a = analyze(Inputs(12.0, 36.0, gamma, 0.0, 0.0, 0.0, 1.0, 1.0, 0.5), "direct")
    np.testing.assert_allclose(np.sort(a.eig.real[0, 1]), [-6.0, -6.0, 0.0], atol=1e-6)
    assert stability_counts(a.eig.real, a.eig.imag) == {"n_unstable": 0, "n_marginal": 1}


def test_a_root_in_the_right_half_plane_counts_as_unstable():
    real = np.array([[[-1.0, -2.0, 1e-3]] * 3, [[-1.0, -2.0, -3.0]] * 3])
    imag = np.zeros_like(real)
    assert stability_counts(real, imag) == {"n_unstable": 1, "n_marginal": 0}
