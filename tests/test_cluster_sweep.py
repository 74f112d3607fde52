"""Cluster sweeps on Dask (docs/cluster.md, issue 12): a LocalCluster of two worker processes
runs the real closed loop (the shipped linear plant with NASA's synthetic model, no trim, on a
0.5 s horizon); the merged file must equal a single-process sweep of the same spec bitwise in
every numeric dataset, also after a worker is killed inside a task and after the client is
killed and resumed, with no combination lost or run twice."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("hafc_jax.closed_loop")
distributed = pytest.importorskip("distributed")

from test_reliability_sigkill import assert_bitwise_equal  # noqa: E402

from hafc_jax.io import Results, ResultsFileError  # noqa: E402
from hafc_jax.io.shards import list_shards, read_shard, shard_dir_for  # noqa: E402
from hafc_jax.sweep import Engine, Options, loads_spec, run_sweep  # noqa: E402
from hafc_jax.sweep.backend import closed_loop_backend, prepare  # noqa: E402
from hafc_jax.sweep.cluster import Cluster, plan_blocks, run_cluster_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
SPEC = f"""
name = "cluster"
base = "{LINEAR}"
[overrides]
linear_model = "nasa_synthetic"
duration_s = 0.5
direct = true
[grid]
gamma = {{linspace = [0.0, 2000.0, 24]}}
mu = [0.0, 1.0]
"""
N = 48
BATCH = 4  # 12 chunks
BLOCK = 8  # 6 blocks (tasks) of 2 chunks
HAFC = [sys.executable, "-c", "import sys; from hafc_jax.cli.main import main; sys.exit(main())"]
# `hafc sweep` SIGKILLing itself at its K-th write of a `done` mask: the client's merges are its
# only HDF5 writes after the results file is created, so K = 2 dies inside the second merge,
# between that block's data rows (flushed) and its done entries.
HAFC_KILLED_AT_DONE_WRITE = [
    sys.executable,
    "-c",
    "import os, signal, sys, h5py\n"
    "k = int(os.environ['KILL_AT_DONE']); n = [0]\n"
    "orig = h5py.Dataset.__setitem__\n"
    "def setitem(self, key, value):\n"
    "    if self.name == '/done':\n"
    "        n[0] += 1\n"
    "        if n[0] == k: os.kill(os.getpid(), signal.SIGKILL)\n"
    "    orig(self, key, value)\n"
    "h5py.Dataset.__setitem__ = setitem\n"
    "from hafc_jax.cli.main import main; sys.exit(main())",
]


def _writable(path, timeout_s=60.0):
    """``path`` opened ``r+`` once no one writes it: after the client's death the scheduler is
    idle, but a worker may still be closing the shard of a block it was running (seen once in
    CI under load: "file is already open for write")."""
    import time

    t0 = time.monotonic()
    while True:
        try:
            return h5py.File(path, "r+")
        except OSError:
            if time.monotonic() - t0 > timeout_s:
                raise
            time.sleep(0.5)


@pytest.fixture(scope="module")
def spec():
    return loads_spec(SPEC)


@pytest.fixture(scope="module")
def backend(spec):
    config, params, sim, _ = closed_loop_backend(spec)
    return config, params, sim


@pytest.fixture(scope="module")
def ref(tmp_path_factory, spec, backend):
    """The single-process sweep of the same spec and batch size."""
    config, params, sim = backend
    out = tmp_path_factory.mktemp("ref") / "ref.h5"
    engine = Engine(config, params, sim, prepare=prepare(config))
    run_sweep(spec, out, engine, Options(batch_size=BATCH, progress=False))
    return out


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    )
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def cluster_sweep(spec, backend, out, client, **kw):
    config, params, sim = backend
    kw.setdefault("batch_size", BATCH)
    kw.setdefault("block_size", BLOCK)
    on = {k: kw.pop(k) for k in ("block_size", "shard_dir", "lock_wait_s") if k in kw}
    # a restarted worker reads the compilation back
    cluster = Cluster(client, compilation_cache=True, log=lambda s: None, **on)
    engine = Engine(config, params, sim, prepare=prepare(config))
    return run_cluster_sweep(spec, out, engine, cluster, Options(progress=False, **kw))


def worker_pids(client) -> set[int]:
    return set(client.run(os.getpid).values())


def test_blocks_are_whole_chunks_of_the_single_machine_runner():
    todo = np.array([0, 1, 2, 5, 9, 10, 11, 23])
    blocks = plan_blocks(todo, 24, 4, 8)
    assert [(s, e) for s, e, _ in blocks] == [(0, 8), (8, 16), (16, 24)]
    np.testing.assert_array_equal(np.concatenate([r for _, _, r in blocks]), todo)
    assert plan_blocks(np.array([17]), 24, 4, 8)[0][:2] == (16, 24)


def test_merged_file_equals_a_single_process_sweep_bitwise(tmp_path, spec, backend, ref, client):
    out = tmp_path / "cl.h5"
    report = cluster_sweep(spec, backend, out, client)
    assert_bitwise_equal(out, ref)
    assert (report.n_run, report.n_already_done, report.n_blocks) == (N, 0, N // BLOCK)
    assert sorted(t["start"] for t in report.tasks) == list(range(0, N, BLOCK))
    assert all(t["n_found_done"] == 0 and t["merged"] == BLOCK for t in report.tasks)
    assert len({t["pid"] for t in report.tasks}) == 2  # both workers took blocks
    # compiled once per worker process: no later task of a process compiles again
    assert all(t["compiles"] == 0 for t in report.tasks if t["task_number"] > 1)
    assert not shard_dir_for(out).exists()  # every shard merged and removed
    # the same attributes as the single-machine file (values: all but the creation time)
    with h5py.File(out, "r") as f, h5py.File(ref, "r") as g:
        assert sorted(f.attrs) == sorted(g.attrs)
        for k in g.attrs:
            if k not in ("created_utc", "git_dirty"):
                assert str(f.attrs[k]) == str(g.attrs[k]), k
    with Results(out) as r:
        assert r.done.all() and (r.metric("status") == 0).all()


def test_a_worker_killed_inside_a_task_loses_only_its_unwritten_chunk(
    tmp_path, spec, backend, ref, client
):
    def die_at_second_done_write():  # runs in one worker: SIGKILL inside its 2nd chunk write
        import h5py

        n = [0]
        orig = h5py.Dataset.__setitem__

        def setitem(self, key, value):
            if self.name == "/done":
                n[0] += 1
                if n[0] == 2:  # the 2nd chunk's rows are flushed, their done mask is not
                    os.kill(os.getpid(), signal.SIGKILL)
            orig(self, key, value)

        h5py.Dataset.__setitem__ = setitem
        return os.getpid()

    victim_addr = sorted(client.scheduler_info()["workers"])[0]
    victim = client.run(die_at_second_done_write, workers=[victim_addr])[victim_addr]
    out = tmp_path / "killed.h5"
    report = cluster_sweep(spec, backend, out, client)
    assert victim not in worker_pids(client)  # it died (and its nanny started a new one)
    assert victim not in {t["pid"] for t in report.tasks}
    assert_bitwise_equal(out, ref)
    # the killed task ran again elsewhere and resumed its shard: its first chunk was kept
    retried = [t for t in report.tasks if t["n_found_done"]]
    assert len(retried) == 1 and retried[0]["n_found_done"] == BATCH and retried[0]["recovered"]
    # nothing lost, nothing computed twice but the killed chunk
    assert sum(t["merged"] for t in report.tasks) == N == report.n_run
    assert sum(t["n_run"] for t in report.tasks) == N - BATCH
    client.wait_for_workers(2, timeout=60)


def wait_idle(client, timeout=120.0):
    """Until no worker executes a task (a killed client's running tasks run to their end)."""

    def executing(dask_worker):
        return len(dask_worker.state.executing) + len(dask_worker.state.long_running)

    from distributed.comm.core import CommClosedError

    deadline = time.monotonic() + timeout
    busy = None
    while time.monotonic() < deadline:
        try:
            busy = client.run(executing)
        except CommClosedError:  # a worker died as we asked (its nanny restarts it): ask again
            time.sleep(0.2)
            continue
        if not any(busy.values()):
            return
        time.sleep(0.2)
    raise AssertionError(f"the cluster is still busy: {busy}")


# 4 s, not 2: in the CI run of 0039519 (files a-c just ended) every block of the four workers
# had ended by the client's second merge (n_done = N), 2 s a round being shorter than the
# client's stall between its merges on the 2 loaded cores; the same test passed 8 of 8 alone.
# Under the workers' TTL (tests/conftest.py CLUSTER4_WORKER_TTL_S, 8 s), as the plugin holds
# the worker's event loop while it sleeps.
SLOW_START_S = 4.0


@contextlib.contextmanager
def slow_block_starts(client, seconds: float = SLOW_START_S):
    """Every block task starts ``seconds`` late on its worker (a worker plugin sleeping in the
    task's transition to executing, which also holds the worker's event loop): the blocks run
    in rounds of one a worker, so a client killed in its second merge (the first round's
    results) leaves a round that never starts, whatever the machine's load. Without it the
    blocks (milliseconds each) and the client's merges race: in the CI run of d28dafc, on a
    loaded machine, every block of the four workers had ended by the second merge."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class SlowStart(WorkerPlugin):  # defined here: pickled by value to the workers
        name = "hafc-test-slow-start"

        def transition(self, key, start, finish, **kw):
            if finish == "executing" and str(key).startswith("hafc-block-"):
                time.sleep(seconds)

    client.register_plugin(SlowStart())
    try:
        yield
    finally:
        client.unregister_worker_plugin(SlowStart.name)


@pytest.mark.parametrize("workers", ["client", "cluster4"])  # 2 and 4 worker processes
def test_a_killed_client_resumes_from_its_shards_bitwise_equal(
    tmp_path, spec, backend, ref, workers, request
):
    client = request.getfixturevalue(workers)
    spec_file = tmp_path / "cluster.toml"
    spec_file.write_text(SPEC)
    out = tmp_path / "resumed.h5"
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "KILL_AT_DONE": "2"}
    address = client.scheduler.address
    argv = ["sweep", str(spec_file), "-o", str(out), "--batch-size", str(BATCH)]
    # one chunk a block: more blocks than workers, so some have not started when it dies
    argv += ["--block-size", str(BATCH), "--cluster", address, "--no-progress"]
    with slow_block_starts(client):
        p = subprocess.run(
            [*HAFC_KILLED_AT_DONE_WRITE, *argv], env=env, capture_output=True, text=True,
            timeout=300,
        )  # fmt: skip
        assert p.returncode == -signal.SIGKILL, p.stderr
        wait_idle(client)
    with h5py.File(out, "r", swmr=True) as f:  # the killed client left its flags set
        done_out = f["done"][...] == 1
    assert done_out.sum() == BATCH  # the first merged block
    left = [read_shard(s) for s in list_shards(shard_dir_for(out))]
    assert left, "the block being merged when the client died keeps its shard"
    done = done_out.copy()
    for info in left:
        done[info.start : info.stop] |= info.done
    n_done = int(done.sum())
    assert BATCH < n_done < N  # the second block is in its shard; some never started

    # a shard of another spec or other code is refused, and nothing is changed
    before = out.read_bytes()
    for attr in ("code_hash", "spec_hash"):
        with _writable(left[0].path) as f:
            good = f.attrs[attr]
            f.attrs[attr] = "0" * 64
        with pytest.raises(ResultsFileError, match="different (code|sweep spec)") as e:
            cluster_sweep(spec, backend, out, client, resume=True)
        assert "\n" not in str(e.value)
        assert out.read_bytes() == before and left[0].path.exists()
        with h5py.File(left[0].path, "r+") as f:
            f.attrs[attr] = good

    r = subprocess.run(
        [*HAFC, *argv, "--resume"], env=env, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert f"{N - n_done} combinations run ({n_done} already done) of {N}" in r.stdout
    assert "was killed" in r.stderr  # the killed client's flags were cleared, and said so
    assert_bitwise_equal(out, ref)
    assert not shard_dir_for(out).exists()
