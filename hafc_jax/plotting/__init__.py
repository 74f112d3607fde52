"""Figures (the only package that imports matplotlib). Functions take NumPy arrays and return a
``matplotlib.figure.Figure``; ``save`` writes it. Root loci live in ``root_locus.py``."""

from ._common import OutputPathError as OutputPathError
from ._common import check_output as check_output
from ._common import check_output_dir as check_output_dir
from ._common import save as save
from .metrics import HeatmapData as HeatmapData
from .metrics import heatmap as heatmap
from .metrics import metric_curves as metric_curves
from .time_history import time_histories as time_histories
from .weights import weight_histories as weight_histories
