"""The metric observers, one line each, in the order of ``closed_loop.Metrics``' fields and of a
results file's datasets.

Adding a metric is one new file in this folder and one line here (docs/design.md, "How to add a
metric"). Importing this module imports no JAX (the observers import theirs on first use).
"""

from __future__ import annotations

import importlib

# the modules of this folder that hold an observer (each defines ``OBSERVER``), one line each
_MODULES = (
    "tracking",  # ise, max_abs_error
    "high_frequency",  # hf_fraction, hf_fraction_elevator
    "saturation",  # saturated_time_s
    "weights",  # weight_norm_peak/final(_indirect)
    "indirect",  # indirect_error
    "status",  # status, failure_time_s
    "excitation",  # pe_alpha0, pe_alpha1, pe_gamma, pe_gamma_norm
    "bounds",  # bound_usage_peak, bound_barrier
    "effort",  # elevator_energy
    "excursion",  # alpha_excursion_peak, beta_excursion_peak
)

OBSERVERS = tuple(importlib.import_module(f"{__package__}.{m}").OBSERVER for m in _MODULES)

# every per-run metric by name, in order
METRICS = {m.name: m for o in OBSERVERS for m in o.metrics}
