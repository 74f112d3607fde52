"""Cluster faults with four workers (docs/cluster.md, "Faults and resume"; issue 18): the
sweep of tests/test_cluster_sweep.py (the linear plant, 48 combinations, chunks of 4, blocks of
8) on `hafc sweep --cluster local:4`'s own LocalCluster (tests/conftest.py's ``cluster4``),
with workers SIGKILLed or SIGSTOPped at random moments (a seeded RNG draws them) and the shard
folder unwritable or full. Each sweep either ends bitwise equal to the single-process sweep
(every numeric dataset, statuses and done mask included), every block merged exactly once, the
cluster idle and the shard folder gone; or stops with one line and resumes to that file.
The long run (10^5 combinations, two kills, memory over time): benchmarks/cluster_faults.py.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import CLUSTER4_WORKER_TTL_S
from test_cluster_sweep import (
    BATCH,
    BLOCK,
    SPEC,
    N,
    backend,  # noqa: F401  (fixtures)
    cluster_sweep,
    ref,  # noqa: F401
    slow_block_starts,
    wait_idle,
)
from test_reliability_sigkill import assert_bitwise_equal

from hafc_jax.io.shards import list_shards, read_shard, shard_dir_for
from hafc_jax.sweep import Engine, Options, loads_spec, run_sweep
from hafc_jax.sweep.backend import closed_loop_backend, prepare
from hafc_jax.sweep.cluster import PROGRESS_TOPIC, ClusterError

N_CHUNKS = N // BATCH  # 12, in 6 blocks (tasks) of 2 chunks


@pytest.fixture(scope="module")
def spec():
    """test_cluster_sweep's sweep (0.5 s): the shard-folder tests' sizes are set for it."""
    return loads_spec(SPEC)


@pytest.fixture(scope="module")
def long(tmp_path_factory, cluster4):
    """``(spec, backend, ref)`` of the SIGKILL tests: the same sweep with a 60-s horizon, its
    single-process reference, and one warm-up sweep as one task (one worker compiles, the
    others load). The progress events come a block (2 chunks) at a time and the first wave of
    4 blocks on the 4 workers ends together, so a fault drawn at chunk 8 is sent during the
    second wave: at 0.5 s and at 6 s that wave was over before the second fault of
    test_two_workers_sigkilled_at_random_moments went out (CI, 2026-12-24: "sweep ended before
    fault SIGKILL at chunk 8"). The shard-folder tests keep the 0.5-s sweep (their tmpfs sizes
    are set for its shards)."""
    assert "duration_s = 0.5" in SPEC
    spec = loads_spec(SPEC.replace("duration_s = 0.5", "duration_s = 60.0"))
    config, params, sim, _ = closed_loop_backend(spec)
    out = tmp_path_factory.mktemp("long_ref") / "ref.h5"
    engine = Engine(config, params, sim, prepare=prepare(config))
    run_sweep(spec, out, engine, Options(batch_size=BATCH, progress=False))
    warm = tmp_path_factory.mktemp("long_warm") / "warm.h5"
    cluster_sweep(spec, (config, params, sim), warm, cluster4, block_size=N)
    assert_bitwise_equal(warm, out)
    return spec, (config, params, sim), out


def _topics(dask_scheduler):
    return [k for k in dask_scheduler.get_events() if k.startswith(PROGRESS_TOPIC)]


def _progress_events(old, dask_scheduler):
    ev = dask_scheduler.get_events()
    return sum(len(ev[k]) for k in list(ev) if k.startswith(PROGRESS_TOPIC) and k not in old)


def _holders(client, prefix: str) -> set[str]:
    """Workers holding the result of a task whose key starts with ``prefix``."""
    return {w for k, ws in client.who_has().items() if str(k).startswith(prefix) for w in ws}


class Faults(threading.Thread):
    """Signals workers while a sweep runs: the i-th fault ``(k, delay, sig, target)`` is sent
    ``delay`` seconds after the k-th chunk a worker wrote (counted from the workers' progress
    events of the runs that start after this thread) to a random worker of ``target``: "any",
    "busy" (executing a task), "holding" (holding a finished block's result) or "job" (holding
    the sweep's job, which every task needs); any worker if none is.
    Records what it did in ``log`` and the pids it signalled."""

    def __init__(self, client, rng, faults):
        super().__init__(daemon=True)
        self.client, self.rng, self.faults = client, rng, list(faults)
        self.old_topics = set(client.run_on_scheduler(_topics))
        self.done = threading.Event()
        self.log: list[str] = []
        self.pids: list[int] = []
        self.addrs: list[str] = []
        self.error: BaseException | None = None

    def chunks_written(self) -> int:
        return self.client.run_on_scheduler(_progress_events, sorted(self.old_topics))

    def run(self):
        try:
            for k, delay, sig, target in self.faults:
                while self.chunks_written() < k and not self.done.is_set():
                    time.sleep(0.02)
                time.sleep(delay)
                if self.done.is_set():
                    self.log.append(f"sweep ended before fault {sig.name} at chunk {k}")
                    return
                pids = self.client.run(os.getpid)
                pids = {a: p for a, p in pids.items() if p not in self.pids}
                if target == "busy":
                    busy = self.client.run(
                        lambda dask_worker: len(dask_worker.state.executing), workers=list(pids)
                    )
                    pids = {a: p for a, p in pids.items() if busy.get(a)} or pids
                elif target in ("holding", "job"):
                    held = _holders(
                        self.client, "hafc-block" if target == "holding" else "hafc-job"
                    )
                    pids = {a: p for a, p in pids.items() if a in held} or pids
                addr = sorted(pids)[int(self.rng.integers(len(pids)))]
                os.kill(pids[addr], sig)
                self.pids.append(pids[addr])
                self.addrs.append(addr)
                self.log.append(
                    f"{sig.name} pid {pids[addr]} ({target}) at {self.chunks_written()} "
                    f"chunks (drawn: {delay:.2f} s after chunk {k})"
                )
        except BaseException as exc:  # reported by the test
            self.error = exc

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.join(timeout=30)


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def draw(rng, n_faults):
    """k-th chunk and delay of each fault: spread over the sweep, the last 4 chunks left."""
    ks = np.sort(rng.choice(np.arange(1, N_CHUNKS - 3), size=n_faults, replace=False))
    return [(int(k), float(rng.uniform(0.0, 0.3))) for k in ks]


def assert_clean_end(out, ref_path, report, client):  # noqa: F811
    """Bitwise equal; each block merged by exactly one task and each row once; nothing left
    running that could write a shard later; the shard folder gone."""
    assert_bitwise_equal(out, ref_path)
    starts = sorted(t["start"] for t in report.tasks)
    assert starts == list(range(0, N, BLOCK)), starts  # one finished task a block
    assert sum(t["merged"] for t in report.tasks) == N == report.n_run
    wait_idle(client)  # a task still running (e.g. recomputed) would write a shard after it
    assert not shard_dir_for(out).exists(), list_shards(shard_dir_for(out))
    assert_bitwise_equal(out, ref_path)


def test_one_worker_sigkilled_at_a_random_moment(tmp_path, long, cluster4):
    long_spec, long_backend, long_ref = long
    # a worker holding a finished block's result, if one does: Dask recomputes a lost result
    # that the client still holds, which ran a merged block again into a new shard after the
    # sweep (fixed: the client releases each result before merging its shard)
    rng = np.random.default_rng(1801)
    out = tmp_path / "one.h5"
    plan = [(*kd, signal.SIGKILL, "holding") for kd in draw(rng, 1)]
    with Faults(cluster4, rng, plan) as faults:
        report = cluster_sweep(long_spec, long_backend, out, cluster4)
    print("; ".join(faults.log))
    assert faults.error is None and len(faults.pids) == 1, (faults.error, faults.log)
    assert_clean_end(out, long_ref, report, cluster4)
    assert faults.pids[0] not in set(cluster4.run(os.getpid).values())
    cluster4.wait_for_workers(4, timeout=120)


def test_two_workers_sigkilled_at_random_moments(tmp_path, long, cluster4):
    long_spec, long_backend, long_ref = long
    rng = np.random.default_rng(1802)
    out = tmp_path / "two.h5"
    # The first one a worker holding the job: it was scattered, Dask's memory manager keeps one
    # copy of scattered data and cannot recompute it, so every task left was cancelled (fixed:
    # the job is a task's result). The second any worker.
    targets = ("job", "any")
    plan = [(*kd, signal.SIGKILL, t) for kd, t in zip(draw(rng, 2), targets, strict=True)]
    # every block starts 1 s late (a test-only worker plugin): the blocks' rounds do not end
    # together, so the count of written chunks stays at a round's end for a second before the
    # next round's blocks run. Without it the second fault (drawn at chunk 8, the first round's
    # end) found the sweep over in the CI run of 45b7f9e ("sweep ended before fault SIGKILL at
    # chunk 8", the first fault sent 4 chunks late), as at 0.5 s and 6 s horizons before
    with slow_block_starts(cluster4, 1.0), Faults(cluster4, rng, plan) as faults:
        report = cluster_sweep(long_spec, long_backend, out, cluster4)
    print("; ".join(faults.log))
    assert faults.error is None and len(faults.pids) == 2, (faults.error, faults.log)
    assert_clean_end(out, long_ref, report, cluster4)
    assert not set(faults.pids) & set(cluster4.run(os.getpid).values())
    cluster4.wait_for_workers(4, timeout=120)


def test_a_sigstopped_worker_is_given_up_after_the_ttl_and_its_task_runs_elsewhere(
    tmp_path,
    spec,  # noqa: F811
    backend,  # noqa: F811
    ref,  # noqa: F811
    cluster4,
):
    """A worker SIGSTOPped inside a task stops heartbeating: the scheduler gives it up after
    the worker TTL (``distributed.scheduler.worker-ttl``) and has its nanny kill and restart it;
    its task runs again elsewhere and resumes the shard. The stopped worker is SIGCONTed the
    moment the scheduler gives it up (its task may then write on until the nanny's kill): the
    shard's writer lock keeps the two tasks of the block apart and the merge copies each row
    once. Without the TTL (Dask's default is 5 minutes) the sweep would wait: bounded here."""
    rng = np.random.default_rng(1803)
    out = tmp_path / "stopped.h5"
    ((k, d),) = draw(rng, 1)
    result: dict = {}

    def sweep():
        try:
            result["report"] = cluster_sweep(spec, backend, out, cluster4)
        except BaseException as exc:
            result["error"] = exc

    t0 = time.monotonic()
    with Faults(cluster4, rng, [(k, d, signal.SIGSTOP, "busy")]) as faults:
        runner = threading.Thread(target=sweep, daemon=True)
        runner.start()
        while not faults.pids and faults.is_alive():
            time.sleep(0.05)
        assert faults.pids, faults.log
        stopped_at = time.monotonic()
        given_up = None
        while given_up is None and time.monotonic() - stopped_at < 6 * CLUSTER4_WORKER_TTL_S:
            for _, msg in cluster4.get_events("scheduler"):
                if msg.get("action") == "worker-ttl-timed-out" and faults.addrs[0] in msg.get(
                    "workers", ()
                ):
                    given_up = time.monotonic() - stopped_at
            time.sleep(0.1)
        with contextlib.suppress(ProcessLookupError):
            os.kill(faults.pids[0], signal.SIGCONT)
        runner.join(timeout=120)
    print(
        f"{'; '.join(faults.log)}; given up after {given_up} s; sweep {time.monotonic() - t0:.1f} s"
    )
    assert given_up is not None and given_up >= CLUSTER4_WORKER_TTL_S - 1, given_up
    assert not runner.is_alive(), "the sweep hangs on a stopped worker"
    assert "error" not in result, str(result.get("error"))
    assert_clean_end(out, ref, result["report"], cluster4)
    deadline = time.monotonic() + 30
    while faults.pids[0] in set(cluster4.run(os.getpid).values()):
        assert time.monotonic() < deadline, "the stopped worker is still there"
        time.sleep(0.2)
    while _alive(faults.pids[0]):  # gone: killed by its nanny, or closed
        assert time.monotonic() < deadline, f"pid {faults.pids[0]} still runs"
        time.sleep(0.2)
    # Not promised: that the worker comes back. Its nanny restarts it after the kill; but one
    # SIGCONTed within the nanny's grace (4 s) may close gracefully, and its nanny with it, so
    # the cluster goes on with a worker fewer (Dask's behaviour; docs/cluster.md)
    assert len(cluster4.scheduler_info()["workers"]) >= 3


def test_local_clusters_give_up_on_a_silent_worker_after_a_minute(monkeypatch):
    """`--cluster local:N`'s scheduler: worker TTL 60 s (Dask's default is 5 minutes), unless
    the environment sets Dask's own (DASK_DISTRIBUTED__SCHEDULER__WORKER_TTL)."""
    import distributed

    from hafc_jax.sweep.cluster import LOCAL_WORKER_TTL, _open_client

    seen = []

    class Started(Exception):
        pass

    def fake_cluster(**kw):
        seen.append(kw)
        raise Started

    monkeypatch.setattr(distributed, "LocalCluster", fake_cluster)
    monkeypatch.delenv("DASK_DISTRIBUTED__SCHEDULER__WORKER_TTL", raising=False)
    with pytest.raises(Started):
        _open_client("local:2")
    monkeypatch.setenv("DASK_DISTRIBUTED__SCHEDULER__WORKER_TTL", "30s")
    with pytest.raises(Started):
        _open_client("local:2")
    assert LOCAL_WORKER_TTL == "60s"
    assert [kw["scheduler_kwargs"] for kw in seen] == [{"worker_ttl": "60s"}, None]


@contextlib.contextmanager
def small_tmpfs(path: Path, size: str):
    """A tmpfs of ``size`` mounted at ``path`` (a real full file system: needs root), yielding
    a function that remounts it with another size; None where it cannot be mounted."""
    path.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                       capture_output=True)  # fmt: skip
    if p.returncode != 0:
        yield None
        return

    def resize(new):
        subprocess.run(["mount", "-o", f"remount,size={new}", str(path)], check=True)

    try:
        yield resize
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def _fill_after(n_writes):  # runs in each worker: its n-th h5py write fails as a full disk does
    import errno

    import h5py

    orig = getattr(h5py.Dataset, "_hafc_orig_setitem", h5py.Dataset.__setitem__)
    h5py.Dataset._hafc_orig_setitem = orig
    count = [0]

    def setitem(self, key, value):
        count[0] += 1
        if count[0] >= n_writes:
            raise OSError(errno.ENOSPC, "No space left on device (injected)")
        orig(self, key, value)

    h5py.Dataset.__setitem__ = setitem


def _unfill():
    import h5py

    if hasattr(h5py.Dataset, "_hafc_orig_setitem"):
        h5py.Dataset.__setitem__ = h5py.Dataset._hafc_orig_setitem


def test_an_unwritable_shard_folder_is_one_line_before_anything_runs(
    tmp_path,
    spec,  # noqa: F811
    backend,  # noqa: F811
    ref,  # noqa: F811
    cluster4,
):
    """Read-only (a read-only tmpfs as root, mode 0555 otherwise): refused with one line naming
    the folder, nothing written; once writable, the same command with --resume runs it all."""
    shards, out = tmp_path / "shards", tmp_path / "ro.h5"
    with small_tmpfs(shards, "8m") as resize:
        if resize is not None:
            subprocess.run(["mount", "-o", "remount,ro", str(shards)], check=True)
        else:
            shards.chmod(0o555)
        with pytest.raises(ClusterError) as e:
            cluster_sweep(spec, backend, out, cluster4, shard_dir=shards)
        msg = str(e.value)
        assert "\n" not in msg and f"the shard folder {shards} is not writable" in msg, msg
        assert not out.exists() and not list(shards.iterdir())
        if resize is not None:
            subprocess.run(["mount", "-o", "remount,rw", str(shards)], check=True)
        else:
            shards.chmod(0o755)
        report = cluster_sweep(spec, backend, out, cluster4, shard_dir=shards, resume=True)
        assert report.n_run == N
        assert_bitwise_equal(out, ref)
    # with nothing left to run, the probe leaves no shard folder behind
    assert cluster_sweep(spec, backend, out, cluster4, resume=True).n_run == 0
    assert not shard_dir_for(out).exists()


def test_a_shard_folder_full_part_way_stops_with_one_line_then_resumes(
    tmp_path,
    spec,  # noqa: F811
    backend,  # noqa: F811
    ref,  # noqa: F811
    cluster4,
):
    """A 64 kB tmpfs (one shard of ~49 kB fits, not two of the four in flight; as root: a real
    ENOSPC from the kernel, wherever HDF5 meets it; otherwise every worker's 60th h5py write
    fails with an injected ENOSPC): the sweep stops with one line naming the shard folder once
    the tasks still running have ended (a resume refuses a shard that is being written),
    keeping every shard; enlarged, --resume merges them and runs exactly the rest, bitwise
    equal."""
    shards, out = tmp_path / "shards", tmp_path / "full.h5"
    with small_tmpfs(shards, "64k") as resize:
        if resize is None:
            cluster4.run(_fill_after, 60)
        try:
            with pytest.raises(ClusterError) as e:
                cluster_sweep(spec, backend, out, cluster4, shard_dir=shards)
        finally:
            if resize is None:
                cluster4.run(_unfill)
        msg = str(e.value)
        assert "\n" not in msg and f"cannot write the shard folder {shards} (No space left" in msg
        assert "continue with --resume" in msg, msg
        wait_idle(cluster4, timeout=1.0)  # the client waited for the running tasks
        done = np.zeros(N, dtype=bool)
        with h5py.File(out, "r") as f:  # the client closed it: no flags left set
            done |= f["done"][...] == 1
        n_file = int(done.sum())
        for info in (read_shard(p) for p in list_shards(shards)):
            assert info.writer is None
            done[info.start : info.stop] |= info.done
        n_done = int(done.sum())
        print(f"full: {n_file} rows in the file, {n_done - n_file} more in shards; {msg}")
        assert n_done < N
        if resize is not None:
            resize("16m")
        report = cluster_sweep(spec, backend, out, cluster4, shard_dir=shards, resume=True)
        assert (report.n_already_done, report.n_run) == (n_done, N - n_done)
        assert report.n_merged_at_start == n_done - n_file
        assert_bitwise_equal(out, ref)
        assert not list_shards(shards)
