"""Memory and disk caps, checked before anything is allocated, traced or written.

A sweep holds, whatever its chunking, some bytes per combination of the whole grid (the done
mask, the list of combinations to run, the ``combination`` scale written at creation) and one
chunk's outputs several times over (``chunking.SAFETY_FACTOR``). Both are estimated from the
spec and the config alone and compared with the **memory cap** before the plant is built or
anything traced; the results file's full size is compared with the **file cap** (by default the
free space where it goes) before it is created. ``hafc simulate`` holds one run's history:
:func:`check_simulation` estimates it from the config's horizon before the run.

The memory cap is ``--memory-cap`` (``hafc sweep``), else the environment variable
``HAFC_MEMORY_CAP``, else half the host's available memory (at most ``DEFAULT_MAX_CAP``); the
file cap ``--max-file-size``, else ``HAFC_MAX_FILE_SIZE``, else the free disk space. Sizes are
bytes or a number with a unit: ``512MiB``, ``2GB``, ``1.5GiB``, ``4e9``.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
from pathlib import Path

from .chunking import SAFETY_FACTOR
from .spec import SpecError

MEMORY_CAP_ENV = "HAFC_MEMORY_CAP"
FILE_CAP_ENV = "HAFC_MAX_FILE_SIZE"
DEFAULT_MAX_CAP = 8 * 1024**3
# Host bytes a sweep holds per combination of the grid: the done mask read back (1), the
# combinations to run (8, int64), the `combination` scale made at creation (8), and slack.
BOOKKEEPING_BYTES_PER_COMBINATION = 24
# Bytes a saved history sample takes in the closed loop's History (docs/design.md lists 23
# float64 columns: t, omega, omega_ref, x, surfaces, command, two selected weights, u_direct);
# 32 columns leave room for new fields.
HISTORY_BYTES_PER_SAMPLE = 32 * 8
# Stored bytes of a run besides its history: parameters, indices, metrics (about 60 columns).
METRIC_BYTES_PER_RUN = 1024
_UNITS = {
    "": 1,
    "b": 1,
    "k": 1000,
    "kb": 1000,
    "m": 1000**2,
    "mb": 1000**2,
    "g": 1000**3,
    "gb": 1000**3,
    "t": 1000**4,
    "tb": 1000**4,
    "kib": 1024,
    "mib": 1024**2,
    "gib": 1024**3,
    "tib": 1024**4,
}


class BudgetError(SpecError):
    """A sweep or run that would pass a memory or disk cap (one line)."""


def fmt_bytes(n: float) -> str:
    for unit, size in (("TiB", 1024**4), ("GiB", 1024**3), ("MiB", 1024**2), ("KiB", 1024)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def parse_size(text: str | int | float, what: str = "size") -> int:
    """``"512MiB"``, ``"2GB"``, ``"4e9"``, 1024 -> bytes (a positive integer)."""
    if isinstance(text, bool):
        raise BudgetError(f"{what} must be a size such as 512MiB or 2GB, got {text!r}")
    if isinstance(text, int | float):
        value, unit = float(text), ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", str(text))
        if not m or m.group(2).lower() not in _UNITS:
            raise BudgetError(f"{what} must be a size such as 512MiB or 2GB, got {text!r}")
        value, unit = float(m.group(1)), m.group(2).lower()
    n = value * _UNITS[unit]
    if not math.isfinite(n) or n < 1:
        raise BudgetError(f"{what} must be a positive size, got {text!r}")
    return int(n)


def _available_memory() -> int:
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 2 * 1024**3


def memory_cap(explicit: str | int | None = None) -> int:
    """The memory cap in bytes: ``explicit``, else $HAFC_MEMORY_CAP, else half the available
    host memory, at most DEFAULT_MAX_CAP."""
    if explicit is not None:
        return parse_size(explicit, "--memory-cap")
    env = os.environ.get(MEMORY_CAP_ENV)
    if env:
        return parse_size(env, MEMORY_CAP_ENV)
    return max(64 * 1024**2, min(_available_memory() // 2, DEFAULT_MAX_CAP))


def file_cap(out_path: str | Path, explicit: str | int | None = None) -> int:
    """The most bytes the results file may take: ``explicit``, else $HAFC_MAX_FILE_SIZE, else
    the free space of the output's file system."""
    if explicit is not None:
        return parse_size(explicit, "--max-file-size")
    env = os.environ.get(FILE_CAP_ENV)
    if env:
        return parse_size(env, FILE_CAP_ENV)
    p = Path(out_path).absolute().parent
    while not p.exists() and p != p.parent:
        p = p.parent
    try:  # at least 1 byte: a full disk is "over the file cap", not a bad --max-file-size
        return max(1, int(shutil.disk_usage(p).free))
    except OSError:
        return 2**62


def check_grid_size(shape: tuple[int, ...], cap: int) -> int:
    """The number of combinations (exact, Python ints) if its bookkeeping fits the cap."""
    n = math.prod(int(s) for s in shape)
    need = n * BOOKKEEPING_BYTES_PER_COMBINATION
    if n >= 2**62 or need > cap:
        dims = " x ".join(str(s) for s in shape)
        raise BudgetError(
            f"the grid has {n:.4g} combinations ({dims}): its bookkeeping alone needs "
            f"{fmt_bytes(need)}, over the memory cap of {fmt_bytes(cap)}; split the sweep "
            f"(or raise --memory-cap / {MEMORY_CAP_ENV})"
        )
    return n


def horizon_samples(config) -> int | None:
    """Saved history samples of one run from the config's horizon (duration_s, dt,
    save_every), or None for a config without them (test doubles). Refuses a horizon that is
    not a finite, positive number of steps, before anything is built or traced."""
    duration = getattr(config, "duration_s", None)
    dt = getattr(config, "dt", None)
    if duration is None or dt is None:
        return None
    every = getattr(config, "save_every", 1) or 1
    try:
        duration, dt, every = float(duration), float(dt), int(every)
    except (TypeError, ValueError):
        raise BudgetError(f"duration_s {duration!r} and dt {dt!r} must be numbers") from None
    if not (math.isfinite(duration) and duration > 0):
        raise BudgetError(f"duration_s must be a finite positive number of seconds, got {duration}")
    if not (math.isfinite(dt) and dt > 0):
        raise BudgetError(f"dt must be a finite positive number of seconds, got {dt}")
    steps = duration / dt
    return math.ceil(steps / max(every, 1)) + 1


HORIZON_KEYS = ("duration_s", "dt", "delay_max_s")


def check_horizon_overrides(overrides) -> None:
    """Overrides (``[overrides]``, ``--set``) of the horizon must be finite positive numbers:
    refused before the config is loaded (an infinite duration is an infinite number of steps)."""
    for key in HORIZON_KEYS:
        if key not in overrides:
            continue
        v = overrides[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            continue  # the config's own validation names the type
        if not math.isfinite(v) or v <= 0 and key != "delay_max_s" or v < 0:
            raise BudgetError(f"{key} must be a finite positive number of seconds, got {v}")


def run_history_bytes(config) -> int | None:
    samples = horizon_samples(config)
    return None if samples is None else samples * HISTORY_BYTES_PER_SAMPLE


def check_simulation(config, cap: int | str | None = None, *, histories: bool = True) -> int:
    """For ``hafc simulate`` (and the sweep): refuse, before anything is built or traced, a
    horizon whose single-run history (times the safety factor) passes the memory cap.
    Returns the estimated bytes (0 when the config has no horizon fields)."""
    cap = memory_cap(cap) if not isinstance(cap, int) else cap
    per = run_history_bytes(config)
    if per is None or not histories:
        return 0
    need = per * SAFETY_FACTOR
    if need > cap:
        raise BudgetError(
            f"one run of duration_s = {config.duration_s:g} at dt = {config.dt:g} keeps "
            f"{horizon_samples(config):.4g} history samples, about {fmt_bytes(need)} in memory, "
            f"over the memory cap of {fmt_bytes(cap)}; shorten the run, raise save_every, or "
            f"raise the cap ({MEMORY_CAP_ENV})"
        )
    return need


def check_chunk(per_run_bytes: int, batch_size: int, cap: int, *, given: bool) -> None:
    """One chunk in flight (its outputs SAFETY_FACTOR times over) must fit the cap."""
    need = max(1, per_run_bytes) * SAFETY_FACTOR * batch_size
    if need > cap:
        fix = "lower --batch-size" if given and batch_size > 1 else "shorten the runs"
        raise BudgetError(
            f"a chunk of {batch_size} runs needs about {fmt_bytes(need)} "
            f"({fmt_bytes(per_run_bytes)} of outputs a run), over the memory cap of "
            f"{fmt_bytes(cap)}; {fix} or raise --memory-cap / {MEMORY_CAP_ENV}"
        )


def check_file(n: int, stored_bytes_per_run: int, cap: int, out_path) -> int:
    need = n * (stored_bytes_per_run + METRIC_BYTES_PER_RUN // 4)
    if need > cap:
        raise BudgetError(
            f"{out_path} would take about {fmt_bytes(need)} ({n} combinations), over the file "
            f"cap of {fmt_bytes(cap)} (free disk space unless --max-file-size / {FILE_CAP_ENV} "
            "is set); store fewer histories ([output] histories = false or history_stride) or "
            "split the sweep"
        )
    return need


def check_writable(out_path: str | Path, *, must_exist: bool = False) -> None:
    """The output can be written: an existing one is a writable regular file; otherwise its
    first existing ancestor is a writable directory (not a regular file). Checked before the
    plant is built, so that a bad path is reported at once."""
    p = Path(out_path)
    if p.exists() or p.is_symlink():
        if p.is_dir():
            raise BudgetError(f"output {p} is a directory")
        if not p.is_file():
            raise BudgetError(f"output {p} is not a regular file")
        if not os.access(p, os.R_OK | os.W_OK):
            raise BudgetError(f"output {p} is not writable")
        parent = p.absolute().parent
    elif must_exist:
        raise BudgetError(f"results file not found: {p}")
    else:
        parent = p.absolute().parent
        while not parent.exists():
            if parent == parent.parent:
                break
            parent = parent.parent
        if parent.exists() and not parent.is_dir():
            raise BudgetError(f"output {p}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BudgetError(f"output {p}: directory {parent} is not writable")
    if not must_exist:
        _probe_directory(p, parent)


def _probe_directory(p: Path, parent: Path) -> None:
    """Make and remove a directory in ``parent``, the output's first existing ancestor:
    ``os.access`` answers yes to root everywhere, also where nothing can be made (``/proc``, a
    read-only mount). Nothing is left behind."""
    missing = p.absolute().parent != parent
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".hafc-probe-", dir=parent))
    except OSError as exc:
        why = exc.strerror or str(exc)
        if missing:
            below = p.absolute().parent
            raise BudgetError(
                f"output {p}: directory {below} does not exist and cannot be made in {parent} "
                f"({why})"
            ) from None
        raise BudgetError(f"output {p}: directory {parent} is not writable ({why})") from None
