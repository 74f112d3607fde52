"""The sweep runner with the TEST-ONLY FAKE simulate (tests/test_sweep_fake.py): chunking,
padding without retrace, interruption and resume, refusals, bounded memory."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import NamedTuple

import h5py
import jax
import numpy as np
import pytest
from test_sweep_fake import (
    FakeConfig,
    Interrupt,
    _one,
    failing_simulate,
    fake_default_params,
    fake_simulate_batch,
    run_fake_sweep,
)

from hafc_jax.io import ResultsFileError, SweepWriter
from hafc_jax.sweep import Engine, Options, SpecError, loads_spec, run_sweep
from hafc_jax.sweep.chunking import auto_batch_size, pad_indices

SPEC = """
name = "fake"
base = "unused.toml"
zip = [["mu", "eta"]]
[grid]
gamma = {logspace = [0, 3, 4], prepend = [0.0]}
mu = [0.0, 1.0, 2.0]
eta = [0.1, 0.2, 0.3]
seed = [0, 1]
"""
VOLATILE_ATTRS = {"created_utc", "batch_size"}


def run(path, spec=SPEC, sim=fake_simulate_batch, config=None, **kw):
    return run_fake_sweep(path, spec, sim=sim, config=config, **kw)


def contents(path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        for k, ds in f.items():
            out[k] = ds[...]
        out["attrs"] = {k: v for k, v in f.attrs.items() if k not in VOLATILE_ATTRS}
    return out


def assert_same_file(a, b):
    ca, cb = contents(a), contents(b)
    assert ca.keys() == cb.keys()
    for k in ca:
        if k == "attrs":
            assert ca[k].keys() == cb[k].keys()
            for name in ca[k]:
                np.testing.assert_array_equal(ca[k][name], cb[k][name], err_msg=name)
        else:
            np.testing.assert_array_equal(ca[k], cb[k], err_msg=k)


@pytest.fixture
def record_writes(monkeypatch):
    written: list[int] = []
    original = SweepWriter.write_chunk

    def spy(self, combos, *args, **kw):
        written.extend(int(c) for c in combos)
        return original(self, combos, *args, **kw)

    monkeypatch.setattr(SweepWriter, "write_chunk", spy)
    return written


def test_full_sweep_matches_direct_simulation(tmp_path):
    rep = run(tmp_path / "a.h5", batch_size=7)
    assert (rep.n_total, rep.n_run, rep.n_chunks) == (30, 30, 5)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert f["done"][...].all()
        gamma, seed = f["param_gamma"][...], f["param_seed"][...]
        assert f["saturated"].dtype == np.uint8  # a boolean metric is stored as uint8
        c = 17
        p = fake_default_params()._replace(
            gamma=gamma[c], mu=f["param_mu"][c], eta=f["param_eta"][c], seed=seed[c]
        )
        ref = _one(FakeConfig(), p)
        # the file holds what this combination's run gives (jit vs eager: rounding only)
        np.testing.assert_allclose(f["ise"][c], ref.metrics.ise, rtol=1e-13)
        np.testing.assert_allclose(f["history_omega"][c], ref.history.omega, rtol=1e-13)
        np.testing.assert_array_equal(f["time"][...], ref.history.t)
        np.testing.assert_array_equal(f.attrs["grid_shape"], [5, 3, 2])


@pytest.mark.parametrize("exc", [Interrupt, KeyboardInterrupt])
def test_interrupted_then_resumed_equals_uninterrupted(tmp_path, record_writes, exc):
    run(tmp_path / "ref.h5", batch_size=4)
    record_writes.clear()
    # gamma == 100 (the 4th of 5 gamma values, 6 combinations each) first appears at
    # combination 18, in the 5th chunk of 4: chunks 1-4 (combinations 0-15) are done
    with pytest.raises(exc):
        run(tmp_path / "cut.h5", sim=failing_simulate(100.0, exc), batch_size=4)
    with h5py.File(tmp_path / "cut.h5", "r") as f:
        done = f["done"][...]
    assert done[:16].all() and not done[16:].any()
    assert sorted(record_writes) == list(range(16))
    rep = run(tmp_path / "cut.h5", resume=True, batch_size=5)  # another batch size on resume
    assert (rep.n_already_done, rep.n_run) == (16, 14)
    assert sorted(record_writes) == list(range(30)), "every combination written exactly once"
    assert_same_file(tmp_path / "ref.h5", tmp_path / "cut.h5")
    again = run(tmp_path / "cut.h5", resume=True)
    assert again.n_run == 0 and sorted(record_writes) == list(range(30))


def test_partly_done_chunk_runs_only_its_missing_rows(tmp_path, record_writes):
    run(tmp_path / "ref.h5", batch_size=30)
    with pytest.raises(Interrupt):
        run(tmp_path / "cut.h5", sim=failing_simulate(1000.0), batch_size=3)
    with h5py.File(tmp_path / "cut.h5", "r+") as f:  # a crash between data and done-mask
        f["done"][4] = 0
    record_writes.clear()
    run(tmp_path / "cut.h5", resume=True)
    assert sorted(record_writes) == [4, *range(24, 30)]
    assert_same_file(tmp_path / "ref.h5", tmp_path / "cut.h5")


def test_resume_with_other_spec_is_refused_and_file_untouched(tmp_path):
    path = tmp_path / "a.h5"
    with pytest.raises(Interrupt):
        run(path, sim=failing_simulate(1000.0), batch_size=5)
    before = path.read_bytes()
    mtime = os.stat(path).st_mtime_ns
    with pytest.raises(ResultsFileError, match="other settings: axes: .* in the file") as info:
        run(path, spec=SPEC.replace("seed = [0, 1]", "seed = [0, 2]"), resume=True)
    assert "\n" not in str(info.value) and "nothing was changed" in str(info.value)
    with pytest.raises(ResultsFileError, match="config dt: 0.1 in the file, 0.2 now"):
        run(path, config=FakeConfig(dt=0.2), resume=True)  # the base config counts too
    assert path.read_bytes() == before and os.stat(path).st_mtime_ns == mtime


def _wider_simulate(config, params):
    """The fake with one metric more: an engine of another version (issue 17 item 4's new
    metrics met a file started before them)."""
    traj = fake_simulate_batch(config, params)
    fields = [(k, jax.Array) for k in traj.metrics._fields] + [("extra", jax.Array)]
    wider = NamedTuple("WiderMetrics", fields)(*traj.metrics, traj.metrics.hf_fraction)
    return traj._replace(metrics=wider)


def test_resume_by_an_engine_with_other_metrics_is_refused_before_writing(tmp_path):
    path = tmp_path / "a.h5"
    run(tmp_path / "ref.h5", batch_size=5)
    with pytest.raises(Interrupt):
        run(path, sim=failing_simulate(1000.0), batch_size=5)
    before = contents(path)
    with pytest.raises(ResultsFileError, match="other outputs \\(new metrics extra\\)") as info:
        run(path, sim=_wider_simulate, resume=True)
    assert "\n" not in str(info.value) and "nothing of this chunk was written" in str(info.value)
    after = contents(path)
    assert after.keys() == before.keys()
    for k in before:
        if k != "attrs":
            np.testing.assert_array_equal(after[k], before[k], err_msg=k)
    assert after["attrs"].keys() == before["attrs"].keys()
    for k, v in before["attrs"].items():
        assert np.array_equal(after["attrs"][k], v), k
    # an engine that names its metrics (the closed loop's) is refused before anything runs
    calls = []

    def counting(config, params):
        calls.append(1)
        return _wider_simulate(config, params)

    names = ("ise", "hf_fraction", "status", "saturated", "extra")
    engine = Engine(FakeConfig(), fake_default_params(), counting, metric_names=names)
    with pytest.raises(ResultsFileError, match="new metrics extra\\): nothing was changed"):
        run_sweep(loads_spec(SPEC), path, engine, Options(resume=True, progress=False))
    assert calls == []
    run(path, resume=True)  # the engine that started it finishes it, as if never refused
    assert_same_file(tmp_path / "ref.h5", path)


def test_existing_output_needs_resume_or_overwrite(tmp_path):
    path = tmp_path / "a.h5"
    run(path, batch_size=30)
    with pytest.raises(ResultsFileError, match="--resume .* --overwrite"):
        run(path)
    rep = run(path, overwrite=True, batch_size=30)
    assert rep.n_run == 30


def test_last_chunk_is_padded_without_retrace(tmp_path):
    traced: list[int] = []

    def one(config, p):
        return _one(config, p)

    @jax.jit
    def batched(params):
        traced.append(params.gamma.shape[0])
        return jax.vmap(one, in_axes=(None, 0))(FakeConfig(), params)

    rep = run(tmp_path / "a.h5", sim=lambda c, p: batched(p), batch_size=8)  # 30 = 8+8+8+6
    assert rep.n_chunks == 4
    assert traced == [8]  # the shape probe's trace is the one the chunks reuse


class OnlyGamma(NamedTuple):
    gamma: float


def test_unknown_axis_against_real_params_and_batch_size_rules(tmp_path):
    with pytest.raises(SpecError, match="'mu' is not a run parameter"):
        run_sweep(
            loads_spec(SPEC),
            tmp_path / "x.h5",
            Engine(FakeConfig(), OnlyGamma(0.0), fake_simulate_batch),
        )
    assert not (tmp_path / "x.h5").exists()
    assert auto_batch_size(1000, 10, budget_bytes=10**9) == 10
    # the memory estimate's 100 runs, rounded down to whole compiled chunks (64 rows a device;
    # this test process has one device): no padded call in a full chunk
    assert auto_batch_size(10**6, 10**6, budget_bytes=4 * 10**8, max_batch=4096) == 64
    assert auto_batch_size(10**6, 10**6, budget_bytes=2 * 10**8, max_batch=4096) == 50
    assert auto_batch_size(10, 10**6, budget_bytes=4 * 10**8, max_batch=4096) == 4096
    assert auto_batch_size(10**12, 5, budget_bytes=10**6) == 1
    assert auto_batch_size(10, 10**6) <= 4096
    np.testing.assert_array_equal(pad_indices(np.array([3, 4]), 4), [3, 4, 4, 4])


MEMORY_SCRIPT = textwrap.dedent(
    """
    import json, resource, sys, time, tracemalloc
    sys.path.insert(0, {tests!r})
    import jax; jax.config.update("jax_enable_x64", True)
    from test_sweep_fake import FakeConfig, fake_default_params, fake_simulate_batch
    from hafc_jax.sweep import Engine, Options, loads_spec, run_sweep
    n = int(sys.argv[1]); out = sys.argv[2]
    spec = loads_spec('name = "m"\\nbase = "x"\\n[grid]\\ngamma = {{linspace = [0, 1, %d]}}\\n'
                      'seed = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]\\n' % (n // 10))
    cfg = FakeConfig(n_time=50)
    base = fake_default_params()
    # a warm-up of the same batch size (2000; a batch is clamped to the grid's size)
    warm = loads_spec('name = "w"\\nbase = "x"\\n[grid]\\ngamma = {{linspace = [0, 1, 2000]}}\\n')
    engine = Engine(cfg, base, fake_simulate_batch)
    run_sweep(warm, out + ".warm", engine, Options(batch_size=2000, progress=False))
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    t = time.perf_counter()
    rep = run_sweep(spec, out, engine, Options(batch_size=2000, progress=False))
    dt = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({{"n": rep.n_run, "tracemalloc_peak_mb": peak / 2**20,
                       "rss_growth_mb": (rss - rss0) / 1024, "rss_mb": rss / 1024,
                       "seconds": dt}}))
    """
)


def test_memory_does_not_grow_with_the_grid(tmp_path):
    script = tmp_path / "mem.py"
    script.write_text(MEMORY_SCRIPT.format(tests=str(Path(__file__).parent)))
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    res = {}
    for n in (10_000, 100_000):
        p = subprocess.run(
            [sys.executable, str(script), str(n), str(tmp_path / f"m{n}.h5")],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert p.returncode == 0, p.stderr[-2000:]
        res[n] = json.loads(p.stdout.strip().splitlines()[-1])
    print("memory:", json.dumps(res))
    small, big = res[10_000], res[100_000]
    assert big["n"] == 100_000
    # Holding the 10^5 histories (50 samples x (3 + 3 + 2) float64 = 3.2 kB each) would be
    # 320 MB; what does grow is O(N) bookkeeping (done mask, index vectors: ~1 MB).
    assert big["tracemalloc_peak_mb"] - small["tracemalloc_peak_mb"] < 8
    assert big["rss_mb"] - small["rss_mb"] < 40


def test_prepare_runs_only_when_something_is_simulated(tmp_path):
    calls = []
    path = tmp_path / "a.h5"
    run(path, batch_size=30, prepare=lambda: calls.append("new"))
    run(path, resume=True, prepare=lambda: calls.append("resume"))  # complete: nothing to do
    assert calls == ["new"]
