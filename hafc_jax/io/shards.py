"""Shards of a cluster sweep (docs/cluster.md): one HDF5 file per block of combinations, written
by the task that runs the block, merged by the client into the one results file.

A shard is a results file of the same schema made by the same writer (``SweepWriter``: created
complete under a temporary name, rows flushed before their done entries, the writer lock, a
killed writer's flags cleared on resume), for the ``block_stop - block_start`` combinations
``block_start .. block_stop - 1``: its row ``i`` is combination ``block_start + i``. Its root
attributes are the results file's plus ``block_start``, ``block_stop`` and ``code_hash`` (the
code that computed it); a shard whose ``spec_hash`` or ``code_hash`` differs from the sweep's is
refused. Only rows with ``done == 1`` are results, so a shard whose task was killed still
counts for every chunk it finished.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .hdf5 import (
    HISTORY_PREFIX,
    INDEX_PREFIX,
    PARAM_PREFIX,
    Layout,
    ResultsFileError,
    SweepWriter,
    _open_for_reading,
)
from .lock import lock_path, probe_writer

SHARD_SUFFIX = ".h5"


def shard_dir_for(out_path: str | Path) -> Path:
    """Where a results file's shards live by default: ``OUT.h5.shards/`` beside it."""
    out_path = Path(out_path)
    return out_path.with_name(out_path.name + ".shards")


def shard_path(shard_dir: str | Path, start: int, stop: int) -> Path:
    return Path(shard_dir) / f"block_{start:012d}_{stop:012d}{SHARD_SUFFIX}"


def list_shards(shard_dir: str | Path) -> list[Path]:
    d = Path(shard_dir)
    if not d.is_dir():
        return []
    return sorted(p for p in d.glob(f"block_*{SHARD_SUFFIX}") if p.is_file())


@dataclass(frozen=True)
class ShardInfo:
    path: Path
    start: int
    stop: int
    spec_hash: str
    code_hash: str
    done: np.ndarray  # (stop - start,) bool
    writer: str | None  # a live writer holding it, described; None when none

    @property
    def n_done(self) -> int:
        return int(self.done.sum())


def _attr(f, name):
    v = f.attrs.get(name)
    return v.decode() if isinstance(v, bytes) else v


def read_shard(path: str | Path) -> ShardInfo:
    """A shard's identity and done mask (a killed writer's shard is read as it was left)."""
    path = Path(path)
    live = probe_writer(path)
    with _open_for_reading(path) as f:
        try:
            start, stop = int(_attr(f, "block_start")), int(_attr(f, "block_stop"))
            done = f["done"][...] == 1
            spec, code = str(_attr(f, "spec_hash")), str(_attr(f, "code_hash"))
        except (KeyError, TypeError, ValueError, OSError) as exc:
            raise ResultsFileError(f"{path} is not a sweep shard ({exc})") from None
    if len(done) != stop - start:
        raise ResultsFileError(f"{path} is damaged: its done mask does not cover its block")
    return ShardInfo(
        path, start, stop, spec, code, done, live.describe() if live is not None else None
    )


def check_shard(info: ShardInfo, spec_hash: str, code_hash: str, n: int) -> None:
    """Refuse (one line) a shard of another spec/config or other code, or outside the grid."""
    if info.spec_hash != spec_hash:
        raise ResultsFileError(
            f"shard {info.path} was written by a different sweep spec or base config (spec hash "
            f"{info.spec_hash[:12]} != {spec_hash[:12]}); nothing was changed. Remove "
            f"{info.path.parent} or use --overwrite"
        )
    if info.code_hash != code_hash:
        raise ResultsFileError(
            f"shard {info.path} was computed by different code (code hash {info.code_hash[:12]} "
            f"!= {code_hash[:12]}); nothing was changed. Remove {info.path.parent} or use "
            "--overwrite"
        )
    if not 0 <= info.start < info.stop <= n:
        raise ResultsFileError(f"shard {info.path} lies outside the grid of {n} combinations")


def open_shard(
    path: str | Path,
    layout: Layout,
    attrs: Mapping[str, object],
    *,
    start: int,
    stop: int,
    batch_size: int,
    wait_s: float = 0.0,
) -> SweepWriter:
    """The shard of block ``start .. stop - 1`` for writing: created, or resumed when a killed
    or earlier task left one (its done rows count; one of other identity is refused). A shard a
    live writer still holds (a task of a client that went away) is waited for up to ``wait_s``.
    """
    path = Path(path)
    deadline = time.monotonic() + wait_s
    while probe_writer(path) is not None and time.monotonic() < deadline:
        time.sleep(0.2)
    if path.exists():
        info = read_shard(path)
        check_shard(info, str(attrs["spec_hash"]), str(attrs["code_hash"]), layout.n)
        if (info.start, info.stop) != (start, stop):
            raise ResultsFileError(f"{path} holds block {info.start}..{info.stop}, not {start}..")
        return SweepWriter.resume(path, str(attrs["spec_hash"]))
    path.parent.mkdir(parents=True, exist_ok=True)
    shard = replace(layout, n=int(stop - start), preallocate=True)  # no allocation mid-task
    full = {**attrs, "block_start": int(start), "block_stop": int(stop)}
    return SweepWriter.create(path, shard, full, batch_size=batch_size)


def merge_shard(writer: SweepWriter, info: ShardInfo, *, rows_per_write: int = 1024) -> int:
    """Copy the rows done in the shard and not yet done in ``writer``'s file into it (data, then
    done mask, piece by piece: the writer's crash safety), and return how many were copied. A
    row already done in the results file is never written again."""
    done_out = writer.done[info.start : info.stop] == 1
    todo = np.flatnonzero(info.done & ~done_out)
    if len(todo) == 0:
        return 0
    with _open_for_reading(info.path) as f:
        names = [str(k) for k in f.keys()]
        params = [k for k in names if k.startswith(PARAM_PREFIX)]
        index = [k for k in names if k.startswith(INDEX_PREFIX)]
        metrics = [str(m) for m in np.atleast_1d(f.attrs["metric_names"]) if m]
        history = [str(h) for h in np.atleast_1d(f.attrs.get("history_names", [""])) if h]
        t = f["time"][...] if "time" in f else None
        # contiguous runs of rows, at most rows_per_write each
        breaks = np.flatnonzero(np.diff(todo) != 1) + 1
        for run in np.split(todo, breaks):
            for lo in range(0, len(run), rows_per_write):
                piece = run[lo : lo + rows_per_write]
                sel = slice(int(piece[0]), int(piece[-1]) + 1)
                writer.write_chunk(
                    piece + info.start,
                    {k.removeprefix(PARAM_PREFIX): f[k][sel] for k in params},
                    {k: f[k][sel] for k in metrics},
                    {k.removeprefix(HISTORY_PREFIX): f[k][sel] for k in history} or None,
                    {k.removeprefix(INDEX_PREFIX): f[k][sel] for k in index},
                    t,
                )
    return int(len(todo))


def remove_shard(path: str | Path) -> None:
    """Delete a merged shard and its lock file (a killed writer leaves the latter)."""
    path = Path(path)
    path.unlink(missing_ok=True)
    lock_path(path).unlink(missing_ok=True)
    path.with_name(path.name + ".partial").unlink(missing_ok=True)
