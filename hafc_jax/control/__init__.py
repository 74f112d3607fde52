"""The controller of section II: reference model, PI, Lyapunov P, inversion, bases, laws."""

from . import _acceleration as acceleration
from . import _direct as direct
from . import _indirect_lyapunov as indirect_lyapunov
from . import _rls as rls
from ._basis import INDIRECT_BASES as INDIRECT_BASES
from ._basis import N_SIGMA_PI as N_SIGMA_PI
from ._basis import BasisScales as BasisScales
from ._basis import FlightState as FlightState
from ._basis import GTMBasis as GTMBasis
from ._basis import IndirectBasis as IndirectBasis
from ._basis import ReducedBasis as ReducedBasis
from ._basis import indirect_basis as indirect_basis
from ._basis import indirect_basis_values as indirect_basis_values
from ._basis import indirect_regressor as indirect_regressor
from ._basis import indirect_size as indirect_size
from ._basis import indirect_x_scale as indirect_x_scale
from ._basis import revised_model_increments as revised_model_increments
from ._basis import sigma_pi_basis as sigma_pi_basis
from ._basis import sigma_pi_index as sigma_pi_index
from ._direct import fixed_order_sum as fixed_order_sum
from ._direct import safe_norm as safe_norm
from ._inversion import dynamic_inversion as dynamic_inversion
from ._inversion import guarded_solve as guarded_solve
from ._lyapunov import PiLyapunov as PiLyapunov
from ._lyapunov import error_matrices as error_matrices
from ._lyapunov import lyapunov_p as lyapunov_p
from ._lyapunov import lyapunov_solve as lyapunov_solve
from ._lyapunov import pi_lyapunov as pi_lyapunov
from ._lyapunov import pi_lyapunov_matrix as pi_lyapunov_matrix
from ._pi import integrator_derivative as integrator_derivative
from ._pi import pi_output as pi_output
from ._reference import doublet as doublet
from ._reference import multisine as multisine
from ._reference import reference_model_derivative as reference_model_derivative

__all__ = [
    "acceleration",
    "direct",
    "indirect_lyapunov",
    "rls",
]
