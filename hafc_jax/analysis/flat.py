"""A ``BatchAnalysis`` (``batch.analyze``) as flat named arrays: the names ``hafc analyze``
stores (docs/analysis.md) and where each comes from in the nested result. Pure NumPy; the HDF5
layer (``io.analysis_store``) writes what this returns."""

from __future__ import annotations

import numpy as np

# the scalar margins stored per loop (the *_all padded arrays stay in memory)
MARGIN_FIELDS = (
    "gain_margin", "phase_margin_deg", "delay_margin_s", "phase_crossover_freq",
    "gain_crossover_freq", "delay_margin_freq", "closed_loop_stable",
)  # fmt: skip


def flatten_analysis(a) -> dict[str, np.ndarray]:
    """A ``hafc_jax.analysis.BatchAnalysis`` as the stored datasets' names and arrays:
    the inputs and the coupling by field (``kp``, ``g``, ...), ``charpoly``, ``eig_real``,
    ``eig_imag``, ``radius_exact``, ``NAME_FIELD`` per approximation (``direct_fast_kp_bar``)
    and ``LOOP_FIELD`` per loop margin (``plant_delay_margin_s``; ``closed_loop_stable`` as
    int8). The one place the nested result is flattened."""
    out = {k: np.asarray(v) for k, v in a.inputs._asdict().items()}
    out.update({k: np.asarray(v) for k, v in a.coupling._asdict().items()})
    out["charpoly"] = np.asarray(a.charpoly)
    out["eig_real"], out["eig_imag"] = np.asarray(a.eig.real), np.asarray(a.eig.imag)
    out["radius_exact"] = np.asarray(a.radius_exact)
    for name, ap in a.approximations.items():
        out.update({f"{name}_{k}": np.asarray(v) for k, v in ap._asdict().items()})
    for loop, m in a.margins._asdict().items():
        for field in MARGIN_FIELDS:
            v = np.asarray(getattr(m, field))
            out[f"{loop}_{field}"] = v.astype(np.int8) if field == "closed_loop_stable" else v
    return out


def field_origins(a) -> dict[str, tuple[str, str, str]]:
    """Stored name -> (group, name within the group, field) of ``flatten_analysis(a)``:
    ('inputs', '', 'kp'), ('approximation', 'direct_fast', 'kp_bar'), ('margins', 'lr',
    'gain_margin'), ('result', '', 'charpoly'), so readers and labels need no name parsing."""
    out = {k: ("inputs", "", k) for k in a.inputs._fields}
    out.update({k: ("coupling", "", k) for k in a.coupling._fields})
    out.update({k: ("result", "", k) for k in ("charpoly", "eig_real", "eig_imag")})
    out["radius_exact"] = ("result", "", "radius_exact")
    for name, ap in a.approximations.items():
        out.update({f"{name}_{k}": ("approximation", name, k) for k in ap._fields})
    for loop in a.margins._fields:
        out.update({f"{loop}_{f}": ("margins", loop, f) for f in MARGIN_FIELDS})
    return out
