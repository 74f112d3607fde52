"""The batch as fixed-size chunks dealt over devices (closed_loop/_devices.py, host_devices.py)
and the sweep's chunk size (sweep/chunking.py).

The main check: the same batch simulated in a process with one host device and in one with two
(chunks dealt round-robin, one compiled program per device) gives the same bytes in every
output leaf, statuses and NaN patterns included; the two-device process also runs an odd batch
(padded to whole chunks, the padding dropped). JAX reads its device count when it starts, hence
subprocesses. tests/test_reproducibility.py has the full matrix (batch sizes, devices, cluster,
resume, every law).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest
from workflow_common import TINY_LINEAR_CONFIG

from hafc_jax.host_devices import DEVICES_ENV, host_devices_env, requested_devices
from hafc_jax.sweep import chunking

CHILD = textwrap.dedent(
    """
    import sys
    import numpy as np
    from hafc_jax.cli.main import _jax_defaults

    _jax_defaults()  # the entry point's defaults: float64, HAFC_JAX_DEVICES host devices
    import jax
    from hafc_jax.closed_loop import (
        batch_devices, compiled_batch, default_params, load_config, simulate_batch, stack_params,
    )

    config_path, n_expected, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    assert jax.config.jax_enable_x64
    assert len(jax.devices()) == n_expected == len(batch_devices()), jax.devices()
    cfg = load_config(config_path)
    # Gamma from 1 to 1e7: the high ones diverge (status 1, NaN-bearing metrics); 16 runs are
    # two chunks of 8, one per device on two devices
    params = stack_params([default_params(cfg, gamma=g) for g in np.logspace(0, 7, 16)])
    traj = simulate_batch(cfg, params)
    n_shards = compiled_batch(cfg)._cache_size()  # one executable per device that computed
    arrays = {
        jax.tree_util.keystr(p): np.asarray(v)
        for p, v in jax.tree_util.tree_flatten_with_path(jax.device_get(traj))[0]
    }
    if n_expected > 1:  # an odd batch: padded to whole chunks, the padding dropped
        odd = simulate_batch(cfg, jax.tree_util.tree_map(lambda a: a[:7], params))
        for p, v in jax.tree_util.tree_flatten_with_path(jax.device_get(odd))[0]:
            arrays["odd" + jax.tree_util.keystr(p)] = np.asarray(v)
    np.savez(out, n_shards=n_shards, **arrays)
    """
)


def _child_env(n: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_NUM_CPU_DEVICES", "XLA_FLAGS")}
    env.update({DEVICES_ENV: str(n), "JAX_PLATFORMS": "cpu", "HAFC_JAX_CACHE": "0"})
    return env


def test_one_and_two_host_devices_give_the_same_bytes(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_LINEAR_CONFIG)
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    procs = {}
    for n in (1, 2):  # both at once: each is mostly start-up and one compile
        cmd = [sys.executable, str(script), str(cfg), str(n), str(tmp_path / f"out{n}.npz")]
        procs[n] = subprocess.Popen(
            cmd, env=_child_env(n), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
    for n, proc in procs.items():
        out, _ = proc.communicate(timeout=600)
        assert proc.returncode == 0, f"{n} device(s):\n{out}"
    one, two = np.load(tmp_path / "out1.npz"), np.load(tmp_path / "out2.npz")
    assert int(one["n_shards"]) == 1 and int(two["n_shards"]) == 2  # both devices computed
    keys = [k for k in one.files if k != "n_shards"]
    assert len(keys) > 10 and ".metrics.status" in keys, one.files
    status = one[".metrics.status"]
    # the batch must hold both outcomes, or equal statuses would prove little
    assert (status == 0).any() and (status != 0).any(), status
    # and non-finite values (failure_time_s is inf where a run did not fail), compared as bytes
    assert any(not np.isfinite(one[k]).all() for k in keys if one[k].dtype.kind == "f")
    for k in keys:
        a, b = one[k], two[k]
        assert a.dtype == b.dtype and a.shape == b.shape, k
        assert a.tobytes() == b.tobytes(), f"{k} differs between 1 and 2 devices"
        odd = two["odd" + k]
        assert odd.shape == (7, *a.shape[1:]), k
        assert odd.tobytes() == a[:7].tobytes(), f"{k}: padded odd batch differs"


def test_requested_devices_and_the_environment(monkeypatch):
    monkeypatch.delenv(DEVICES_ENV, raising=False)
    assert requested_devices() is None
    monkeypatch.setenv(DEVICES_ENV, "3")
    assert requested_devices() == 3
    assert host_devices_env({}) == {"JAX_NUM_CPU_DEVICES": "3"}
    # JAX's own settings win
    assert host_devices_env({"JAX_NUM_CPU_DEVICES": "1"}) == {}
    assert host_devices_env({"XLA_FLAGS": "--xla_force_host_platform_device_count=4"}) == {}
    for bad in ("0", "-1", "two", "1.5"):
        monkeypatch.setenv(DEVICES_ENV, bad)
        with pytest.raises(ValueError, match=DEVICES_ENV):
            requested_devices()


def test_bad_device_count_is_one_line_exit_2(tmp_path):
    env = dict(os.environ, **{DEVICES_ENV: "many"})
    env.pop("JAX_NUM_CPU_DEVICES", None)
    code = "from hafc_jax.cli.main import main; main(['simulate', 'nope.toml'])"
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"hafc: error: {DEVICES_ENV} must be a positive integer, got 'many'"
    ]


def test_pad_rows_repeats_the_last_row():
    from hafc_jax.closed_loop._devices import pad_rows, padded_size

    assert [padded_size(n, 2) for n in (1, 2, 7, 8)] == [2, 2, 8, 8]
    assert padded_size(5, 1) == 5
    tree = {"a": np.arange(3.0), "b": np.arange(6).reshape(3, 2)}
    out = pad_rows(tree, 4)
    np.testing.assert_array_equal(out["a"], [0.0, 1.0, 2.0, 2.0])
    np.testing.assert_array_equal(out["b"], [[0, 1], [2, 3], [4, 5], [4, 5]])


def test_run_chunked_calls_fixed_size_chunks():
    from hafc_jax.closed_loop._devices import chunk_rows, run_chunked

    seen = []

    def call(shared, x):  # a stand-in for the compiled chunk: records the rows of each call
        seen.append(np.asarray(x).copy())
        return {"y": shared + 10 * x}

    cpu = jax.devices()[:1]
    x = np.arange(7.0)
    out = run_chunked(call, (1.0,), (x,), cpu)  # one chunk of 8, the last row repeated
    np.testing.assert_array_equal(out["y"], 1.0 + 10 * x)
    assert [s.tolist() for s in seen] == [[0, 1, 2, 3, 4, 5, 6, 6]]
    seen.clear()
    x = np.arange(100.0)  # more than 3 chunks of 8: chunks of 64
    out = run_chunked(call, (1.0,), (x,), cpu)
    np.testing.assert_array_equal(out["y"], 1.0 + 10 * x)
    assert [len(s) for s in seen] == [64, 64] and seen[1][-1] == 99.0
    assert [chunk_rows(n, 1) for n in (1, 8, 24, 25, 1000)] == [8, 8, 8, 64, 64]
    assert [chunk_rows(n, 2) for n in (16, 48, 49)] == [8, 8, 64]


def test_batch_sizes_are_chunk_multiples():
    assert chunking.batch_multiple(1) == 64 and chunking.batch_multiple(2) == 128
    assert chunking.device_multiple(257, 2) == 256 == chunking.device_multiple(257, 1)
    assert chunking.device_multiple(100, 2) == 100  # below one chunk each: kept (padded later)


def test_no_lapack_call_in_the_batched_step(tmp_path):
    """A LAPACK custom call fans out into XLA's intra-op pool; in a batch split over host
    devices it hung the GTM step (docs/design.md, Devices). The run (step, constants,
    inversion) lowers to none."""
    import hafc_jax
    from hafc_jax.closed_loop import (
        compiled_batch,
        default_params,
        inputs,
        load_config,
        stack_params,
    )

    hafc_jax.enable_x64()
    cfg_path = tmp_path / "tiny.toml"
    cfg_path.write_text(TINY_LINEAR_CONFIG + 'indirect = "rls"\n')
    cfg = load_config(cfg_path)
    params = stack_params([default_params(cfg)] * 2)
    tables, vectors, cn = inputs(cfg, params)
    text = compiled_batch(cfg).lower(tables, vectors, params, cn).as_text()
    assert "stablehlo" in text  # the lowered module
    assert "lapack" not in text
