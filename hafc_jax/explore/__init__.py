"""Exploring results: sweep and tune files as xarray datasets (``dataset``), and the
interactive HTML report (``report``)."""

from .dataset import open_sweep, open_tune

__all__ = ["open_sweep", "open_tune"]
