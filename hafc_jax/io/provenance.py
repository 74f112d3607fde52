"""Provenance stored with every results file: versions and the git commit of the code."""

from __future__ import annotations

import datetime as _dt
import subprocess
from pathlib import Path


def git_commit() -> tuple[str, bool]:
    """(commit, dirty) of the package's checkout; ("unknown", False) outside a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        if commit.returncode != 0:
            return "unknown", False
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        )
        return commit.stdout.strip(), bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        return "unknown", False


def provenance() -> dict[str, str]:
    """What made a results file: package versions, JAX's backend and the git commit (and
    whether the checkout was dirty), as written into every file's attributes."""
    import h5py
    import jax
    import numpy as np

    import hafc_jax

    commit, dirty = git_commit()
    return {
        "hafc_jax_version": hafc_jax.__version__,
        "jax_version": jax.__version__,
        "numpy_version": np.__version__,
        "h5py_version": h5py.__version__,
        "jax_backend": jax.default_backend(),
        "git_commit": commit,
        "git_dirty": "yes" if dirty else "no",
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
