"""Bounded linear stability analysis (paper section III), batched and exact.

See docs/analysis.md for what each function computes and docs/errata.md for the
corrections to the paper's formulas.
"""

from ._precision import PrecisionError as PrecisionError
from .approximations import REGIMES as REGIMES
from .approximations import Approximation as Approximation
from .approximations import approximation_errors as approximation_errors
from .approximations import direct_fast as direct_fast
from .approximations import direct_large_mu_fast as direct_large_mu_fast
from .approximations import direct_large_mu_slow as direct_large_mu_slow
from .approximations import direct_slow as direct_slow
from .approximations import exact_radius as exact_radius
from .approximations import indirect_fast as indirect_fast
from .approximations import indirect_fast_normalised as indirect_fast_normalised
from .approximations import match_roots as match_roots
from .approximations import relative_errors as relative_errors
from .approximations import rls_fast as rls_fast
from .approximations import rls_slow as rls_slow
from .batch import BatchAnalysis as BatchAnalysis
from .batch import Inputs as Inputs
from .batch import analyze as analyze
from .batch import analyze_batch as analyze_batch
from .loops import loop_adaptive_signal as loop_adaptive_signal
from .loops import loop_direct as loop_direct
from .loops import loop_hybrid_rls as loop_hybrid_rls
from .loops import loop_indirect as loop_indirect
from .loops import loop_learning_rate as loop_learning_rate
from .loops import loop_plant_input as loop_plant_input
from .lyapunov import PiLyapunov as PiLyapunov
from .lyapunov import error_matrices as error_matrices
from .lyapunov import lyapunov_solve as lyapunov_solve
from .lyapunov import pi_lyapunov as pi_lyapunov
from .lyapunov import pi_lyapunov_matrix as pi_lyapunov_matrix
from .margins import Margins as Margins
from .margins import margins as margins
from .margins import reset_trace_counts as reset_trace_counts
from .root_locus import RootLocus as RootLocus
from .root_locus import root_locus as root_locus
from .root_locus import track_branches as track_branches
from .roots import eigvals as eigvals
from .roots import on_cpu as on_cpu
from .roots import poly_roots as poly_roots
from .transition import LAWS as LAWS
from .transition import LEARNING_RATE as LEARNING_RATE
from .transition import Coupling as Coupling
from .transition import characteristic_polynomial as characteristic_polynomial
from .transition import characteristic_polynomial_3axis as characteristic_polynomial_3axis
from .transition import direct_coupling as direct_coupling
from .transition import hybrid_rls_coupling as hybrid_rls_coupling
from .transition import indirect_coupling as indirect_coupling
from .transition import law_coupling as law_coupling
from .transition import rls_rate as rls_rate
from .transition import transition_matrix as transition_matrix
from .transition import transition_matrix_3axis as transition_matrix_3axis
