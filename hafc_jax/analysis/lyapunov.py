"""Lyapunov matrix P of eq. (16), ``K^T P + P K = Q``, numerically and in closed form.

The implementation lives in ``hafc_jax.control._lyapunov`` (the closed loop needs it and
control/ imports nothing from analysis/); these are the same functions, under the names the
analysis has always used.
"""

from ..control import PiLyapunov as PiLyapunov
from ..control import error_matrices as error_matrices
from ..control import lyapunov_solve as lyapunov_solve
from ..control import pi_lyapunov as pi_lyapunov
from ..control import pi_lyapunov_matrix as pi_lyapunov_matrix
