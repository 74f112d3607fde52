"""Shared by the tests/test_workflow_*.py files: the tiny linear-plant config they sweep (the
synthetic plant needs no trim; one second with a short doublet)."""

TINY_LINEAR_CONFIG = """
plant = "linear"
linear_model = "nasa_synthetic"
dt = 0.01
duration_s = 1.0
save_every = 10
direct = true
doublet_start_s = 0.1
doublet_half_period_s = 0.3
"""
