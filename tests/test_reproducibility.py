"""The same spec gives the same bytes however the work is split (docs/hdf5.md, "Reproducibility").

The equality matrix: one sweep spec per structure, the nonlinear GTM with the direct law, the
GTM with the hybrid RLS law, and the linear plant with the hybrid RLS law, each swept

- in this process (one device) with batch sizes 1, 7, 64 and 1000 (the grids have 100 and 256
  combinations: 1000 is the whole grid in one sweep chunk, computed as 2-4 compiled chunks of
  64 rows, the last padded);
- in a `hafc sweep` process with two host devices;
- on a Dask LocalCluster of 1, 2 and 4 workers (one device each; the cluster scaled up between
  the sweeps);
- by `hafc sweep` SIGKILLed inside a chunk write, then `--resume`d;

and every numeric dataset of every file (metrics, histories, final weights, parameters,
statuses, the done mask) must equal the batch-1000 file's bytes. A gradient sweep ([output]
gradients, forward-mode Jacobians in the same fixed chunks) is checked over batch sizes and
devices too. The reference values are the engine's own: this is a regression guard on
partition independence, not on accuracy (the accuracy references are elsewhere).

The rows include diverging runs (statuses 1-2, NaN-bearing metrics), compared as bytes.
"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import h5py
import jax
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from test_reliability_sigkill import (  # noqa: E402
    HAFC,
    HAFC_SELF_KILL,
    assert_bitwise_equal,
    numeric_datasets,
)

from hafc_jax.sweep import Engine, Options, loads_spec, run_sweep  # noqa: E402
from hafc_jax.sweep.backend import closed_loop_backend, prepare  # noqa: E402
from hafc_jax.sweep.cluster import Cluster, run_cluster_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GTM = ROOT / "configs" / "gtm_damaged_wing.toml"
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"


def _spec(name: str, base: Path, overrides: str, grid: str, output: str = "") -> str:
    """A sweep spec: the doublet at once (the top of each Gamma grid diverges in 0.2-0.3 s)."""
    head = f'name = "repro_{name}"\nbase = "{base}"\n[overrides]\n'
    doublet = "doublet_start_s = 0.02\ndoublet_half_period_s = 0.05\n"
    return head + doublet + overrides + "[grid]\n" + grid + output


GTM_RUN = "duration_s = 0.2\nsave_every = 5\ndirect = true\n"
LINEAR_RUN = 'linear_model = "nasa_synthetic"\nduration_s = 0.3\nsave_every = 3\ndirect = true\n'
SPECS = {
    "gtm_direct": _spec("gtm_direct", GTM, GTM_RUN + 'indirect = "none"\n',
                        "gamma = {logspace = [1, 9, 10]}\nmu = {linspace = [0.0, 1.0, 10]}\n"),
    "gtm_rls": _spec("gtm_rls", GTM, GTM_RUN + 'indirect = "rls"\n',
                     "gamma = {logspace = [1, 9, 10]}\nr = {logspace = [-1, 4, 10]}\n"),
    "linear_rls": _spec(
        "linear_rls", LINEAR, LINEAR_RUN + 'indirect = "rls"\n',
        "gamma = {logspace = [0, 9, 8]}\nmu = {linspace = [0.0, 1.0, 4]}\n"
        "r = {logspace = [-1, 3, 8]}\n",
    ),
}  # fmt: skip
# a gradient sweep (forward-mode Jacobians, tuning.gradient.ChunkedGradient) on the linear plant
GRADIENT_SPEC = _spec(
    "grad", LINEAR, LINEAR_RUN,
    "gamma = {logspace = [0, 9, 10]}\nmu = {linspace = [0.1, 1.0, 6]}\n",
    '[output]\ngradients = ["gamma", "mu"]\nhistories = false\n',
)  # fmt: skip
REF_BATCH = 1000


def _sweep(spec_text: str, out: Path, batch: int) -> Path:
    spec = loads_spec(spec_text)
    config, params, sim, _ = closed_loop_backend(spec)
    engine = Engine(config, params, sim, prepare=prepare(config))
    run_sweep(spec, out, engine, Options(batch_size=batch, progress=False))
    return out


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    d = tmp_path_factory.mktemp("repro")
    return {**os.environ, "JAX_PLATFORMS": "cpu"}, d


@pytest.fixture(scope="module")
def refs(env):
    _, d = env
    out = {name: _sweep(text, d / f"{name}_ref.h5", REF_BATCH) for name, text in SPECS.items()}
    for name, path in out.items():  # the grids hold both outcomes, or equal bytes prove little
        with h5py.File(path, "r") as f:
            status = f["status"][...]
        assert (status == 0).any() and (status != 0).any(), (name, np.unique(status))
    return out


def test_batch_sizes_give_the_same_bytes(env, refs):
    _, d = env
    for name, text in SPECS.items():
        for batch in (1, 7, 64):
            assert_bitwise_equal(_sweep(text, d / f"{name}_b{batch}.h5", batch), refs[name])


def _hafc(args, env, **kw):
    return subprocess.run(
        [*HAFC, *args], env=env, capture_output=True, text=True, timeout=600, **kw
    )


def _spec_file(d: Path, name: str, text: str) -> Path:
    path = d / f"{name}.toml"
    path.write_text(text)
    return path


def test_two_host_devices_give_the_same_bytes(env, refs):
    e, d = env
    e2 = {k: v for k, v in e.items() if k not in ("JAX_NUM_CPU_DEVICES", "XLA_FLAGS")}
    e2["HAFC_JAX_DEVICES"] = "2"
    for name, text in SPECS.items():
        out = d / f"{name}_dev2.h5"
        argv = ["sweep", str(_spec_file(d, name, text)), "-o", str(out), "--no-progress"]
        p = _hafc([*argv, "--batch-size", str(REF_BATCH)], e2)
        assert p.returncode == 0, p.stderr
        assert_bitwise_equal(out, refs[name])


def test_a_sigkilled_sweep_resumed_gives_the_same_bytes(env, refs):
    e, d = env
    for i, (name, text) in enumerate(SPECS.items()):
        out = d / f"{name}_killed.h5"
        argv = ["sweep", str(_spec_file(d, name, text)), "-o", str(out), "--no-progress"]
        argv += ["--batch-size", "7"]
        # killed inside the write of a chunk: a chunk writes each of its ~40-60 datasets, then
        # its done entries; the 250th-284th write falls in the 4th-7th chunk
        killer = {**e, "KILL_AT_WRITE": str(250 + 17 * i)}
        p = subprocess.run([*HAFC_SELF_KILL, *argv], env=killer, capture_output=True, text=True,
                           timeout=600)  # fmt: skip
        assert p.returncode == -signal.SIGKILL, p.stderr
        with h5py.File(out, "r", swmr=True) as f:
            n_done = int(f["done"][...].sum())
        assert 0 < n_done < 100
        r = _hafc([*argv, "--resume"], e)
        assert r.returncode == 0, r.stderr
        assert_bitwise_equal(out, refs[name])


def test_cluster_of_1_2_4_workers_gives_the_same_bytes(env, refs):
    _, d = env
    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0",
        env={"HAFC_JAX_DEVICES": "1", "JAX_NUM_CPU_DEVICES": "1"},
    )  # fmt: skip
    client = distributed.Client(cluster)
    try:
        for n in (1, 2, 4):
            cluster.scale(n)
            client.wait_for_workers(n, timeout=300)
            for name, text in SPECS.items():
                spec = loads_spec(text)
                config, params, sim, _ = closed_loop_backend(spec)
                out = d / f"{name}_cluster{n}.h5"
                engine = Engine(config, params, sim, prepare=prepare(config))
                on = Cluster(client, block_size=16, compilation_cache=True, log=lambda s: None)
                options = Options(batch_size=16, progress=False)
                report = run_cluster_sweep(spec, out, engine, on, options)
                # the work was split: more than one worker took tasks (which ones, Dask decides)
                assert len({t["pid"] for t in report.tasks}) >= min(n, 2), (name, n)
                assert_bitwise_equal(out, refs[name])
    finally:
        client.close()
        cluster.close()


def test_a_gradient_sweep_gives_the_same_bytes_over_batches_and_devices(env):
    e, d = env
    ref = _sweep(GRADIENT_SPEC, d / "grad_ref.h5", REF_BATCH)
    data = numeric_datasets(ref)
    assert {"objective", "dobjective_dln_gamma", "dobjective_dln_mu"} <= set(data)
    for batch in (1, 7):
        assert_bitwise_equal(_sweep(GRADIENT_SPEC, d / f"grad_b{batch}.h5", batch), ref)
    e2 = {k: v for k, v in e.items() if k not in ("JAX_NUM_CPU_DEVICES", "XLA_FLAGS")}
    e2["HAFC_JAX_DEVICES"] = "2"
    out = d / "grad_dev2.h5"
    spec = _spec_file(d, "grad", GRADIENT_SPEC)
    p = _hafc(["sweep", str(spec), "-o", str(out), "--no-progress", "--batch-size", "64"], e2)
    assert p.returncode == 0, p.stderr
    assert_bitwise_equal(out, ref)


TUNE_SPEC = f"""
name = "repro_tune"
base = "{LINEAR}"
[overrides]
linear_model = "nasa_synthetic"
duration_s = 1.0
doublet_start_s = 0.1
doublet_half_period_s = 0.3
pe_window_s = [0.1, 1.0]
direct = true
indirect = "none"
[tune]
steps = 2
scan = 3
starts = 9                   # 9 starts: two chunks of 8, one a device on two devices
[tune.parameters]
gamma = {{bounds = [10.0, 1e4], coords = "log"}}
mu = {{bounds = [0.0, 0.5], coords = "linear"}}
[tune.constraints]
min_delay_margin_s = 0.05
"""


def test_a_tune_file_gives_the_same_bytes_on_one_and_two_devices(env):
    e, d = env
    spec = _spec_file(d, "tune", TUNE_SPEC)
    files = []
    for n in (1, 2):  # the tuner's scan and gradient batches are split as any batch is
        en = {k: v for k, v in e.items() if k not in ("JAX_NUM_CPU_DEVICES", "XLA_FLAGS")}
        en["HAFC_JAX_DEVICES"] = str(n)
        out = d / f"tune_dev{n}.h5"
        p = _hafc(["tune", str(spec), "-o", str(out), "--no-progress", "--no-check"], en)
        assert p.returncode == 0, p.stderr
        files.append(numeric_datasets(out))
    a, b = files
    assert sorted(a) == sorted(b) and any("objective" in k for k in a), sorted(a)
    timings = [k for k in a if k.rsplit("/", 1)[-1] == "seconds"]  # wall-clock, not results
    assert timings, sorted(a)
    for k in a:
        if k not in timings:
            assert a[k].tobytes() == b[k].tobytes(), f"{k} differs between 1 and 2 devices"


@pytest.mark.parametrize(
    "laws",
    [
        {"direct": True, "indirect": "none"},
        {"direct": True, "indirect": "lyapunov"},
        {"direct": False, "indirect": "rls"},
        {"direct": True, "indirect": "rls", "controller": "sampled"},
    ],
    ids=["direct", "hybrid_lyapunov", "rls_alone", "sampled_hybrid_rls"],
)
def test_every_law_row_is_the_same_alone_and_in_a_batch(laws):
    """The laws and controllers the sweeps above leave out, on the linear plant: 30 rows in one
    batch (chunks of 64) against each row alone (padded to a chunk of 8)."""
    from hafc_jax.closed_loop import default_params, load_config, simulate_batch, stack_params

    over = dict(linear_model="nasa_synthetic", duration_s=0.3, doublet_start_s=0.02,
                doublet_half_period_s=0.05, **laws)  # fmt: skip
    cfg = load_config(LINEAR, overrides=over)
    rows = [
        default_params(cfg, gamma=g, mu=m, lam=g, eta=0.1, r=m * 10)
        for g in np.logspace(0, 9, 10) for m in (0.0, 0.5, 1.0)
    ]  # fmt: skip
    batch = jax.device_get(simulate_batch(cfg, stack_params(rows)))
    status = np.asarray(batch.metrics.status)
    assert (status == 0).any(), status
    if laws["direct"]:  # Gamma up to 1e9 diverges (the RLS law alone does not in 0.3 s)
        assert (status != 0).any(), status
    for i in (0, 7, 17, 29):
        alone = jax.device_get(simulate_batch(cfg, stack_params([rows[i]])))
        for a, b in zip(jax.tree_util.tree_leaves(alone), jax.tree_util.tree_leaves(batch),
                        strict=True):  # fmt: skip
            assert np.asarray(a)[0].tobytes() == np.asarray(b)[i].tobytes(), (laws, i)
