"""Sweeps on a Dask cluster (docs/cluster.md): blocks of whole chunks as Dask tasks, each
writing its own shard, merged by the client into one results file.

The grid's chunks are the single-machine runner's (``batch_size`` combinations, C order, the
last padded); a block is ``block_size / batch_size`` consecutive chunks, one Dask task. A task
runs its block's missing rows through the jitted ``simulate_batch`` (compiled once per worker
process and reused by its later tasks) and writes them, chunk by chunk, into its shard
(``hafc_jax.io.shards``) with its own done mask. The client holds the results file (created as
``run_sweep`` creates it: same layout, same attributes) and merges each finished shard into it,
then deletes the shard.

Faults: a worker that dies mid-task loses at most that task's unwritten chunk, as Dask runs the
task again on another worker and the task resumes its shard. A client that dies leaves the
results file (its merged blocks) and the shards; ``--resume`` merges every shard of the same
spec and code (``spec_hash``, ``code_hash``), then runs only the combinations still not done.
A worker that stops heartbeating is given up after the scheduler's worker TTL (``local:N``:
LOCAL_WORKER_TTL) and its task runs elsewhere; a task that fails (a full shard folder) stops the
sweep with one line once the tasks still running have ended. docs/cluster.md has the table.

Dask is optional (``pip install -e ".[cluster]"``): this module imports it only when a cluster
sweep starts.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import math
import os
import re
import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .chunking import iter_chunks, pad_indices
from .grid import Grid
from .plan import (
    Engine,
    Opened,
    Options,
    Plan,
    SweepReport,
    make_plan,
    open_results,
    ready,
    recovered,
    remaining,
)
from .rows import batched_params, chunk_rows, fields
from .spec import SpecError, SweepSpec

INSTALL_HINT = (
    '--cluster needs Dask distributed, which is not installed: pip install -e ".[cluster]" '
    '(or pip install "dask[distributed]")'
)
# Default blocks: about this many per worker (load balance, bounded loss on a fault), each at
# most MAX_BLOCK_CHUNKS chunks.
BLOCKS_PER_WORKER = 4
MAX_BLOCK_CHUNKS = 64
PROGRESS_TOPIC = "hafc-progress"
# A ``local:N`` scheduler gives up on a worker that has not heartbeaten for this long (a stopped,
# frozen or swapped-out process) and has its nanny kill and restart it; its task runs again
# elsewhere (docs/cluster.md, "Faults"). Dask's default, 5 minutes, is what a scheduler of
# yours uses unless its ``distributed.scheduler.worker-ttl`` says otherwise; the environment's
# DASK_DISTRIBUTED__SCHEDULER__WORKER_TTL overrides this one too.
LOCAL_WORKER_TTL = "60s"
# JAX's monitoring event for an XLA compilation (jax._src.dispatch.BACKEND_COMPILE_EVENT)
BACKEND_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


class ClusterError(SpecError):
    """A cluster sweep that cannot start or go on (one line)."""


def require_dask():
    """The ``distributed`` module, or ClusterError saying what to install."""
    try:
        import distributed
    except ImportError:
        raise ClusterError(INSTALL_HINT) from None
    return distributed


# The parts of the package that decide the numbers of a results row (the physics, the
# controller, the closed loop, the vendored data, the per-run parameters, the grid, the chunk
# conversion and the writer); plotting, analysis, the CLI and docs are left out, so editing them
# does not orphan a cluster sweep's shards.
NUMERIC_PARTS = (
    "__init__.py",
    "parameters.py",
    "_fields.py",
    "_lazy.py",
    "aircraft",
    "plant",
    "control",
    "laws",
    "metrics",
    "closed_loop",
    "cache",
    "data",
    "sweep/grid.py",
    "sweep/chunking.py",
    "sweep/plan.py",
    "sweep/rows.py",
    "io/hdf5.py",
)


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """sha256 of the files of NUMERIC_PARTS and of the JAX/NumPy versions: the code that decides
    the numbers a shard holds. A shard, or a worker, of other code is refused."""
    import jax
    import jaxlib

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    files = []
    for part in NUMERIC_PARTS:
        q = root / part
        files += [q] if q.is_file() else list(q.rglob("*"))
    for p in sorted(files):
        if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".pyc", ".pyo"):
            h.update(p.relative_to(root).as_posix().encode() + b"\0")
            h.update(hashlib.sha256(p.read_bytes()).digest())
    h.update(f"jax {jax.__version__} jaxlib {jaxlib.__version__} numpy {np.__version__}".encode())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# the worker side


@dataclass(frozen=True)
class Job:
    """What every task needs, sent to each worker once (the result of one task, ``_the_job``):
    parameters and layouts, and ``simulate_batch`` by reference (an importable function; never
    compiled code)."""

    config: Any
    base_params: Any  # RunParams of NumPy scalars
    simulate_batch: Callable
    grid: Grid
    batch_size: int
    stride: int
    histories: bool
    layout: Any  # hafc_jax.io.Layout of the whole results file
    attrs: dict  # the shards' root attributes (the results file's, with code_hash)
    shard_dir: str
    code_hash: str
    run_id: str
    compilation_cache: bool
    lock_wait_s: float = 60.0


_WORKER: dict[str, Any] = {"tasks": 0, "compiles": 0, "listening": False}


def _worker_setup(job: Job) -> None:
    import jax

    import hafc_jax

    hafc_jax.enable_x64()  # the package sets no precision at import; the client ran in float64
    if job.compilation_cache:
        from hafc_jax.cache import enable_compilation_cache

        enable_compilation_cache()
    if not _WORKER["listening"]:

        def count(event, duration_secs, **kw):
            if event == BACKEND_COMPILE_EVENT:
                _WORKER["compiles"] += 1

        jax.monitoring.register_event_duration_secs_listener(count)
        _WORKER["listening"] = True
    mine = code_hash()
    if mine != job.code_hash:
        raise ClusterError(
            f"worker {os.uname().nodename} pid {os.getpid()} runs other hafc-jax code (code "
            f"hash {mine[:12]}) than the client ({job.code_hash[:12]}); install the same "
            "checkout on every worker"
        )


@contextlib.contextmanager
def _shard_io(path: Path):
    """A failed write of a shard (a full or read-only file system, an I/O error: HDF5 reports
    them as OSError, or RuntimeError for a failed flush, with a long message; the writer lock
    as ResultsFileError naming the errno) as one line that names the shard folder and the
    reason. Other errors (a shard of another sweep, one still being written) pass unchanged."""
    from hafc_jax.io import ResultsFileError

    try:
        yield
    except (OSError, RuntimeError, ResultsFileError) as exc:
        text = " ".join(str(exc).split())
        code = getattr(exc, "errno", None)
        if not code:
            m = re.search(r"errno = (\d+)|\[Errno (\d+)\]", text)
            code = int(m.group(1) or m.group(2)) if m else None
        if code is None and not isinstance(exc, OSError):
            raise
        reason = os.strerror(code) if code else text[:200]
        raise ClusterError(
            f"cannot write the shard folder {path.parent} ({reason}; shard {path.name} on "
            f"{os.uname().nodename})"
        ) from None


def _discard_if_write_failed(path: Path, exc: BaseException) -> None:
    """A shard whose write failed (``_shard_io``: a full file system) is removed: a failed
    flush may have lost chunks of rows already marked done (a chunk of several rows rewritten,
    compressed to a new place), so it cannot vouch for any of its rows; --resume runs them
    again. Found by tests/test_cluster_faults.py on a full tmpfs: a done row read back as
    zeros after the merge."""
    if isinstance(exc, ClusterError) and str(exc).startswith("cannot write the shard"):
        for p in (path, path.with_name(path.name + ".lock")):  # the lock a failed close kept
            with contextlib.suppress(OSError):
                p.unlink()


def run_block(job: Job, start: int, stop: int, rows: np.ndarray) -> dict:
    """One task: the rows ``rows`` (sorted combination numbers in ``start .. stop - 1``) that are
    not done in the block's shard, chunk by chunk, into the shard. Returns its bookkeeping."""
    from hafc_jax.io.shards import shard_path

    t0 = time.perf_counter()
    _worker_setup(job)
    compiles0 = _WORKER["compiles"]
    t_setup = time.perf_counter() - t0
    path = shard_path(job.shard_dir, start, stop)
    writer = _open_block_shard(job, path, start, stop)
    t_open = time.perf_counter() - t0 - t_setup
    try:
        done = writer.done
        rows = np.asarray(rows, dtype=np.int64)
        todo = rows[done[rows - start] == 0]
        times = _run_rows(job, writer, path, start, todo)
    except BaseException as exc:
        with contextlib.suppress(Exception):  # the first error is the one to report
            writer.close()
        _discard_if_write_failed(path, exc)
        raise
    try:
        with _shard_io(path):
            writer.close()
    except ClusterError as exc:
        _discard_if_write_failed(path, exc)
        raise
    _WORKER["tasks"] += 1
    return {
        "start": int(start),
        "stop": int(stop),
        "n_run": len(todo),
        "n_found_done": int(len(rows) - len(todo)),
        "seconds": time.perf_counter() - t0,
        "seconds_setup": t_setup,
        "seconds_open": t_open,
        **times,
        "compiles": _WORKER["compiles"] - compiles0,
        "task_number": _WORKER["tasks"],  # 1 = this worker process's first task
        "pid": os.getpid(),
        "host": os.uname().nodename,
        "recovered": writer.recovered is not None,
    }


def _open_block_shard(job: Job, path: Path, start: int, stop: int):
    from hafc_jax.io.shards import open_shard

    try:
        with _shard_io(path):
            return open_shard(
                path,
                job.layout,
                job.attrs,
                start=start,
                stop=stop,
                batch_size=job.batch_size,
                wait_s=job.lock_wait_s,
            )
    except ClusterError as exc:  # e.g. created, then the file system filled while it opened
        _discard_if_write_failed(path, exc)
        raise


def _worker_or_none():
    try:
        from distributed import get_worker

        return get_worker()
    except (ImportError, ValueError):
        return None


def _run_rows(job: Job, writer, path: Path, start: int, todo: np.ndarray) -> dict:
    """The rows ``todo`` of the shard at ``path`` (block ``start``), chunk by chunk, as the
    runner does: chunk k+1 is dispatched before chunk k is written. Returns the times."""
    import jax

    t = {"seconds_call": 0.0, "seconds_wait": 0.0, "seconds_write": 0.0}
    worker = _worker_or_none()
    topic = f"{PROGRESS_TOPIC}-{job.run_id}"

    def write(chunk, result):
        t1 = time.perf_counter()
        jax.block_until_ready(result)
        t2 = time.perf_counter()
        out = chunk_rows(job.grid, job.base_params, chunk, result, job.stride, job.histories)
        with _shard_io(path):
            writer.write_chunk(chunk - start, *out)
        t["seconds_wait"] += t2 - t1  # waiting for the results
        t["seconds_write"] += time.perf_counter() - t2
        if worker is not None:
            worker.log_event(topic, {"start": int(start), "n": len(chunk)})

    pending = None
    for chunk in iter_chunks(todo, job.batch_size):
        p = batched_params(job.grid, job.base_params, pad_indices(chunk, job.batch_size))
        t1 = time.perf_counter()
        result = job.simulate_batch(job.config, p)  # traces and compiles on first use
        t["seconds_call"] += time.perf_counter() - t1  # dispatch, and the compile on first use
        if pending is not None:
            write(*pending)
        pending = (chunk, result)
    if pending is not None:
        write(*pending)
    return {**t, "seconds_compute": t["seconds_call"] + t["seconds_wait"]}


# ---------------------------------------------------------------------------------------------
# the client side


@dataclass(frozen=True)
class ClusterReport(SweepReport):
    n_workers: int = 0
    block_size: int = 0
    n_blocks: int = 0
    n_merged_at_start: int = 0  # rows of earlier shards merged by a resume
    dashboard: str | None = None
    tasks: tuple[dict, ...] = field(default_factory=tuple)  # run_block's bookkeeping, + client's


def _open_client(cluster, *, worker_ttl: str | None = None):
    """(client, close) for a Client, ``local:N`` (a LocalCluster of N one-thread worker
    processes, started for the run, whose scheduler restarts a worker silent for ``worker_ttl``:
    LOCAL_WORKER_TTL by default) or a scheduler address."""
    distributed = require_dask()
    if isinstance(cluster, distributed.Client):
        return cluster, lambda: None
    text = str(cluster).strip()
    if text == "local" or text.startswith("local:"):
        n_txt = text.partition(":")[2] or str(os.cpu_count() or 1)
        try:
            n = int(n_txt)
        except ValueError:
            n = 0
        if n < 1:
            raise ClusterError(f"--cluster local:N needs a worker count N >= 1, got {text!r}")
        import logging

        if worker_ttl is None and "DASK_DISTRIBUTED__SCHEDULER__WORKER_TTL" not in os.environ:
            worker_ttl = LOCAL_WORKER_TTL
        lc = distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # a free port (8787 may be another user's)
            silence_logs=logging.ERROR,
            # one JAX device per one-thread worker: the N workers are the parallelism (a worker
            # inheriting hafc's one-host-device-per-core default would oversubscribe the cores)
            env={"HAFC_JAX_DEVICES": "1", "JAX_NUM_CPU_DEVICES": "1"},
            scheduler_kwargs={"worker_ttl": worker_ttl} if worker_ttl else None,
        )
        client = distributed.Client(lc)

        def close():
            client.close()
            lc.close()

        return client, close
    try:
        client = distributed.Client(text, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(
            f"cannot reach the Dask scheduler at {text}: {' '.join(str(exc).split())}"
        ) from None
    return client, client.close


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def _worker_addresses(client) -> list[str]:
    """The addresses of every worker connected now, sorted (some Dask versions list only the
    first five unless asked for all)."""
    try:
        info = client.scheduler_info(n_workers=-1)
    except TypeError:  # a Dask without the argument lists them all
        info = client.scheduler_info()
    return sorted(info.get("workers", {}))


def _dashboard(client) -> str | None:
    try:
        info = client.scheduler_info()
        if "dashboard" not in (info.get("services") or {}):
            return None
        return client.dashboard_link
    except Exception:  # informative only
        return None


def plan_blocks(
    todo: np.ndarray, n: int, batch_size: int, block_size: int
) -> list[tuple[int, int, np.ndarray]]:
    """(start, stop, rows) of each block with work: ``[start, stop)`` are whole chunks of the
    single-machine runner (``block_size`` a multiple of ``batch_size``), rows its not-done ones."""
    out = []
    edges = np.arange(0, n, block_size, dtype=np.int64)
    cut = np.searchsorted(todo, edges)
    cut = np.append(cut, len(todo))
    for i, start in enumerate(edges):
        rows = todo[cut[i] : cut[i + 1]]
        if len(rows):
            out.append((int(start), int(min(start + block_size, n)), rows))
    return out


def default_block_chunks(n_chunks: int, n_workers: int) -> int:
    """Chunks per block: about BLOCKS_PER_WORKER blocks a worker, at most MAX_BLOCK_CHUNKS."""
    per = math.ceil(n_chunks / max(1, BLOCKS_PER_WORKER * max(1, n_workers)))
    return int(min(MAX_BLOCK_CHUNKS, max(1, per)))


@dataclass(frozen=True)
class Cluster:
    """Where and how a sweep runs on Dask. ``address``: a ``distributed.Client``, ``"local:N"``
    or a scheduler address. ``block_size``: combinations per task, rounded up to whole chunks
    (default: about BLOCKS_PER_WORKER blocks a worker). ``shard_dir``: where the tasks write
    their shards (default ``OUT.h5.shards`` beside the results file; every worker must reach it
    under the same path). ``compilation_cache``: JAX's persistent compilation cache on in the
    workers (default: when it is on here). ``log``: where the one-line summary goes (stderr)."""

    address: Any
    block_size: int | None = None
    shard_dir: str | Path | None = None
    compilation_cache: bool | None = None
    lock_wait_s: float = 60.0
    log: Callable[[str], None] | None = None


def run_cluster_sweep(
    spec: SweepSpec,
    out_path: str | Path,
    engine: Engine,
    cluster: Cluster,
    options: Options | None = None,
) -> ClusterReport:
    """``run_sweep`` on a Dask cluster: the same plan (checks, file, resume), the work spread
    as blocks of whole chunks over the workers (module docstring, docs/cluster.md). A cluster
    is connected to only when something is left to run."""
    require_dask()
    plan = make_plan(spec, out_path, engine, options or Options())
    if cluster.block_size is not None and cluster.block_size < 1:
        raise SpecError(f"block size must be >= 1, got {cluster.block_size}")
    shards_at = _shard_folder(plan, cluster)
    infos = _earlier_shards(plan, shards_at)  # checked before anything is touched
    t0 = time.perf_counter()
    opened = open_results(plan)
    close_client: Callable[[], None] | None = None
    try:
        n_merged0 = _take_earlier_shards(opened.writer, infos, plan.options.resume)
        n_done0, todo = remaining(opened.writer)
        base = dict(
            path=plan.out_path,
            n_total=plan.grid.size,
            n_already_done=n_done0,
            batch_size=opened.batch_size,
            n_merged_at_start=n_merged0,
            recovered=recovered(opened.writer),
        )
        if len(todo) == 0:
            return ClusterReport(
                **base, n_run=0, n_chunks=0, seconds=time.perf_counter() - t0,
                first_chunk_seconds=0.0,
            )  # fmt: skip
        opened = ready(plan, opened, layout=True)  # a resume: the shards' layout, from the probe
        client, close_client = _open_client(cluster.address)
        report = _run_blocks(plan, opened, cluster, client, todo, shards_at)
        report = replace(report, **base, seconds=time.perf_counter() - t0)
        with contextlib.suppress(OSError):
            shards_at.rmdir()  # empty now: every shard was merged
        return report
    finally:
        opened.writer.close()
        if close_client is not None:
            close_client()


def _shard_folder(plan: Plan, cluster: Cluster) -> Path:
    if cluster.shard_dir is not None:
        return Path(cluster.shard_dir)
    from hafc_jax.io.shards import shard_dir_for

    return shard_dir_for(plan.out_path)


def _earlier_shards(plan: Plan, shards_at: Path) -> list:
    """The shards an earlier run left, each checked (none being written; on a resume, of this
    spec and code and grid) before anything is touched; an existing results file or shard
    folder without --resume or --overwrite is refused."""
    from hafc_jax.io import ResultsFileError
    from hafc_jax.io.shards import check_shard, list_shards, read_shard

    resume, overwrite = plan.options.resume, plan.options.overwrite
    if plan.out_path.exists() and not (resume or overwrite):
        raise ResultsFileError(
            f"{plan.out_path} exists; pass --resume to continue it or --overwrite to replace it"
        )
    _check_shard_folder(shards_at)
    infos = [read_shard(p) for p in list_shards(shards_at)]
    if infos and not (resume or overwrite):
        raise ResultsFileError(
            f"{shards_at} holds {len(infos)} shards of an interrupted cluster sweep; pass "
            "--resume to use them or --overwrite to discard them"
        )
    mine = code_hash()
    for info in infos:
        if info.writer is not None:
            raise ResultsFileError(
                f"shard {info.path} is being written by a running task ({info.writer}); nothing "
                "was changed. Wait for it to finish (or stop it) first"
            )
        if resume:
            check_shard(info, plan.digest, mine, plan.grid.size)
    return infos


def _take_earlier_shards(writer, infos: list, resume: bool) -> int:
    """Merge (on a resume) or discard the earlier shards, holding the results file's lock;
    returns the rows merged."""
    from hafc_jax.io.shards import merge_shard, remove_shard

    n = 0
    for info in infos:
        if resume:
            n += merge_shard(writer, info)
        remove_shard(info.path)
    return n


def _job(plan: Plan, opened: Opened, cluster: Cluster, shards_at: Path) -> Job:
    compilation_cache = cluster.compilation_cache
    if compilation_cache is None:
        import jax

        compilation_cache = bool(jax.config.jax_compilation_cache_dir)
    engine, mine = plan.engine, code_hash()
    return Job(
        config=engine.config,
        base_params=type(engine.base_params)(
            **{k: np.asarray(v) for k, v in fields(engine.base_params).items()}
        ),
        simulate_batch=engine.simulate_batch,
        grid=plan.grid,
        batch_size=int(opened.batch_size),
        stride=int(plan.stride),
        histories=plan.histories,
        layout=opened.layout,
        attrs={**opened.attrs, "code_hash": mine},
        shard_dir=str(shards_at.resolve()),
        code_hash=mine,
        run_id=uuid.uuid4().hex[:12],
        compilation_cache=bool(compilation_cache),
        lock_wait_s=float(cluster.lock_wait_s),
    )


def _run_blocks(plan, opened, cluster, client, todo, shards_at) -> ClusterReport:
    """The blocks of ``todo`` as tasks on ``client``'s workers, each shard merged as it ends
    (the report's counts; the caller fills in the rest)."""
    batch_size = opened.batch_size
    n_workers = len(_worker_addresses(client))
    if cluster.block_size is None:
        block = default_block_chunks(math.ceil(len(todo) / batch_size), n_workers) * batch_size
    else:
        block = math.ceil(cluster.block_size / batch_size) * batch_size
    blocks = plan_blocks(todo, plan.grid.size, batch_size, block)
    dashboard = _dashboard(client)
    where = "local cluster" if str(cluster.address).startswith("local") else None
    say = cluster.log or (lambda s: print(s, file=sys.stderr))
    say(
        f"hafc sweep: {len(blocks)} blocks of up to {block} combinations on {n_workers} "
        f"Dask workers ({where or client.scheduler.address}); dashboard: "
        + (dashboard or "none")
        + ("" if _has_bokeh() else " (its pages need bokeh: pip install bokeh)")
    )
    job = _job(plan, opened, cluster, shards_at)
    shards_at.mkdir(parents=True, exist_ok=True)
    tasks, first_dt = _drive(client, job, blocks, opened.writer, plan, plan.grid.size - len(todo))
    return ClusterReport(
        path=plan.out_path,
        n_total=plan.grid.size,
        n_already_done=0,
        n_run=int(sum(t["merged"] for t in tasks)),
        batch_size=batch_size,
        n_chunks=int(sum(math.ceil(t["n_run"] / batch_size) for t in tasks)),
        seconds=0.0,
        first_chunk_seconds=first_dt,
        n_workers=n_workers,
        block_size=block,
        n_blocks=sum(1 for t in tasks if t["n_run"]),
        dashboard=dashboard,
        tasks=tuple(tasks),
    )


def _check_shard_folder(d: Path) -> None:
    """The shard folder can be made and takes a new file, as the client sees it (each worker's
    own view is checked by its first shard); else one line naming it, before anything is
    written. A folder made for the probe is removed again (it is made when tasks start)."""
    probe = d / f".hafc-probe-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    made = not d.exists()
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
        if made:
            d.rmdir()
    except OSError as exc:
        raise ClusterError(
            f"the shard folder {d} is not writable ({exc.strerror or exc}); nothing was run. "
            "Fix it or choose another with --shard-dir"
        ) from None


def _wait_for_tasks(client, run_id: str, timeout_s: float) -> None:
    """Until no worker executes a block task of this run (cancelled ones run to their end: a
    thread cannot be stopped), so that their shards are closed for a --resume."""
    prefix = f"hafc-block-{run_id}-"

    def running(dask_worker):
        st = dask_worker.state
        return sum(str(ts.key).startswith(prefix) for ts in (*st.executing, *st.long_running))

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if not any(client.run(running).values()):
                return
        except Exception:  # the cluster is going away: nothing to wait for
            return
        time.sleep(0.2)


def _the_job(job: Job) -> Job:
    return job


class _Progress:
    """One bar over the grid: the tasks' chunk events as they come, a finished block's rest
    when its shard is merged (never counted twice)."""

    def __init__(self, plan: Plan, blocks, n_done0: int):
        from .runner import progress_bar

        self.bar = progress_bar(plan, n_done0)
        self.todo_of = {start: len(rows) for start, _, rows in blocks}
        self.counted = dict.fromkeys(self.todo_of, 0)
        self.finished: set[int] = set()
        self.lock = threading.Lock()

    def on_event(self, event) -> None:
        _, msg = event
        with self.lock:
            s = int(msg["start"])
            if s in self.finished or s not in self.counted:
                return
            k = min(int(msg["n"]), self.todo_of[s] - self.counted[s])
            self.counted[s] += k
            self.bar.update(k)

    def finish(self, s: int) -> None:
        with self.lock:
            self.finished.add(s)
            self.bar.update(self.todo_of[s] - self.counted[s])
            self.counted[s] = self.todo_of[s]


def _submit(client, job: Job, blocks) -> tuple[dict, dict]:
    """One task per block: (futures by key, submission times by key)."""
    # The job as a task holding it, not scattered data: Dask's active memory manager drops
    # the replicas of scattered data down to one, and data that was scattered cannot be
    # recomputed, so losing the worker that held the last copy cancelled every task left;
    # a task's result is recomputed from its spec (kept by the scheduler) when it is lost.
    job_f = client.submit(_the_job, job, key=f"hafc-job-{job.run_id}", pure=False)
    futures, submitted = {}, {}
    # The blocks dealt round-robin over the workers present now, as a loose restriction (a
    # lost worker's blocks go to the others; work stealing may still move them): left to
    # itself the scheduler placed every block beside the job's one copy (its dependency),
    # seen in CI as all 7 blocks of a sweep on one of 4 workers.
    workers = _worker_addresses(client)
    for i, (start, stop, rows) in enumerate(blocks):
        fut = client.submit(
            run_block,
            job_f,
            start,
            stop,
            rows,
            key=f"hafc-block-{job.run_id}-{start}",
            pure=False,
            priority=-i,  # in grid order
            workers=[workers[i % len(workers)]] if workers else None,
            allow_other_workers=True,
        )
        futures[fut.key] = fut
        submitted[fut.key] = time.perf_counter()
    return futures, submitted


def _merge(writer, job: Job, res: dict) -> dict:
    """A finished task's shard merged into the results file and removed; its bookkeeping."""
    from hafc_jax.io.shards import merge_shard, read_shard, remove_shard, shard_path

    t1 = time.perf_counter()
    info = read_shard(shard_path(job.shard_dir, res["start"], res["stop"]))
    merged = merge_shard(writer, info)
    remove_shard(info.path)
    return {**res, "merged": merged, "seconds_merge": time.perf_counter() - t1}


def _drive(client, job: Job, blocks, writer, plan: Plan, n_done0: int):
    """Submit one task per block, merge each finished shard, keep one progress bar."""
    from distributed import as_completed

    progress = _Progress(plan, blocks, n_done0)
    topic = f"{PROGRESS_TOPIC}-{job.run_id}"
    client.subscribe_topic(topic, progress.on_event)
    t0 = time.perf_counter()
    first_dt = None
    tasks = []
    futures: dict = {}
    try:
        futures, submitted = _submit(client, job, blocks)
        for fut in as_completed(list(futures.values())):
            try:
                res = fut.result()
                # Released before its shard is merged: a finished task's result held by a
                # worker that dies later would otherwise be recomputed (Dask recomputes a lost
                # key that a client still holds), running the block again into a new shard
                # after it was merged and removed.
                futures.pop(fut.key).release()
            except Exception as exc:
                start = int(str(fut.key).rsplit("-", 1)[1])
                # the others are cancelled; those running are waited for (their shards, for
                # the resume, are then closed: a resume refuses a shard still being written)
                client.cancel(list(futures.values()))
                _wait_for_tasks(client, job.run_id, job.lock_wait_s)
                raise ClusterError(
                    f"block {start}.. failed on the cluster ({type(exc).__name__}: "
                    f"{' '.join(str(exc).split())[:300]}); the merged blocks are kept in "
                    f"{plan.out_path}, continue with --resume"
                ) from None
            waited = time.perf_counter() - submitted[fut.key]
            tasks.append({**_merge(writer, job, res), "seconds_client": waited})
            progress.finish(res["start"])
            if first_dt is None:
                first_dt = time.perf_counter() - t0
    except BaseException:
        client.cancel(list(futures.values()))
        raise
    finally:
        progress.bar.close()
        with contextlib.suppress(Exception):  # the connection may be gone
            client.unsubscribe_topic(topic)
    return tasks, first_dt or 0.0


__all__ = [
    "Cluster",
    "ClusterError",
    "ClusterReport",
    "INSTALL_HINT",
    "code_hash",
    "plan_blocks",
    "require_dask",
    "run_block",
    "run_cluster_sweep",
]
