"""Shared figure helpers (object-oriented matplotlib: no pyplot, no global state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .. import parameters as _names


def symbol(axis: str) -> str:
    """The paper's symbol of a run parameter (hafc_jax.parameters: the one table of them)."""
    return _names.symbol(axis)


def fmt(v) -> str:
    v = float(v)
    if v == 0:
        return "0"
    if v == int(v) and abs(v) < 1e4:
        return str(int(v))
    e = np.log10(abs(v))
    if e == int(e):
        return f"$10^{{{int(e)}}}$" if v > 0 else f"$-10^{{{int(e)}}}$"
    return f"{v:.3g}"


def label(values: dict[str, float], axes: list[str]) -> str:
    """'Γ = 10^3, μ = 0' for the given axes of one combination."""
    return ", ".join(f"{symbol(a)} = {fmt(values[a])}" for a in axes)


def new_figure(
    nrows: int = 1, ncols: int = 1, *, width: float = 7.0, height: float = 3.6, sharex: bool = True
):
    fig = Figure(figsize=(width, height * nrows), layout="constrained")
    axs = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axs


def set_value_scale(ax, values, which: str = "x") -> None:
    """Log scale for values spanning decades (symlog when 0, e.g. 'no adaptation', is in)."""
    v = np.asarray(values, dtype=float)
    pos = v[v > 0]
    if len(pos) >= 2 and pos.max() / pos.min() >= 100:
        setter = ax.set_xscale if which == "x" else ax.set_yscale
        if (v <= 0).any():
            setter("symlog", linthresh=float(pos.min()))
        else:
            setter("log")


class OutputPathError(ValueError):
    """A figure path that cannot be written (one line)."""


def check_output_dir(directory: str | Path) -> Path:
    """The directory a figure goes to must exist, or be creatable as one new level: its parent
    must exist. A mistyped path then fails instead of growing a tree of directories."""
    d = Path(directory)
    if d.is_dir():
        return d
    if d.exists():
        raise OutputPathError(f"{d} exists and is not a directory")
    if not d.parent.is_dir():
        raise OutputPathError(
            f"directory {d.parent} does not exist (only the last directory of an output path "
            "is created)"
        )
    return d


def check_output(path: str | Path) -> Path:
    """Check a figure path before any work: a file extension matplotlib can write, and a
    directory per :func:`check_output_dir`."""
    from matplotlib.backend_bases import FigureCanvasBase

    path = Path(path)
    known = sorted(FigureCanvasBase.get_supported_filetypes())
    ext = path.suffix[1:].lower()
    if not ext:
        raise OutputPathError(f"{path}: no file extension (figure formats: {', '.join(known)})")
    if ext not in known:
        raise OutputPathError(
            f"{path}: unknown figure format '{ext}' (figure formats: {', '.join(known)})"
        )
    check_output_dir(path.parent)
    return path


def save(fig: Figure, path: str | Path, dpi: int = 130) -> Path:
    """Write ``fig`` to ``path`` (checked by :func:`check_output`; creates at most its
    directory, one level)."""
    path = check_output(path)
    path.parent.mkdir(exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
