"""The results file: readable by xarray (h5netcdf) with the right coordinates, schema details,
crash-safe creation, and the Results reader. Data come from the TEST-ONLY FAKE simulate."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import xarray as xr
from test_sweep_fake import fake_simulate_batch, run_fake_sweep

from hafc_jax.io import Results, ResultsFileError, read_attr
from hafc_jax.sweep import loads_spec

SPEC = """
name = "io"
description = "xarray check"
base = "unused.toml"
zip = [["lam", "r"]]
[grid]
gamma = {logspace = [1, 3, 3], prepend = [0.0]}
lam = [0.0, 1e4, 1e4]
r = [0.0, 0.0, 1e4]
seed = [0, 1]
[output]
history_stride = 3
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    path = tmp_path_factory.mktemp("io") / "r.h5"
    run_fake_sweep(path, SPEC, batch_size=5)
    return path


def test_xarray_opens_the_file_with_grid_coordinates(results):
    with xr.open_dataset(results, engine="h5netcdf") as ds:
        assert ds.sizes["combination"] == 24
        np.testing.assert_array_equal(ds["gamma"].values, [0.0, 10.0, 100.0, 1000.0])
        np.testing.assert_array_equal(ds["seed"].values, [0, 1])
        assert ds["lam"].dims == ("zip_lam_r",) and ds["r"].dims == ("zip_lam_r",)
        np.testing.assert_array_equal(ds["r"].values, [0.0, 0.0, 1e4])
        assert list(ds["rate"].values) == ["p", "q", "r"]
        assert list(ds["surface"].values) == ["aileron", "elevator", "rudder"]
        assert ds["ise"].dims == ("combination", "rate")
        assert ds["history_omega"].dims == ("combination", "time", "rate")
        assert ds["history_surfaces"].dims == ("combination", "time", "surface")
        np.testing.assert_allclose(ds["time"].values, np.arange(0, 12, 3) * 0.1)
        assert ds["done"].dtype == np.uint8 and ds["saturated"].dtype == np.uint8
        assert (ds["done"] == 1).all()
        # the flat combination number is the C-order ravel of the grid
        shape = tuple(ds.attrs["grid_shape"])
        assert shape == (4, 3, 2)
        g = ds["param_gamma"].values.reshape(shape)
        np.testing.assert_array_equal(g[:, 0, 0], ds["gamma"].values)
        np.testing.assert_array_equal(ds["index_gamma"].values.reshape(shape)[:, 1, 1], range(4))
        r = ds["param_r"].values.reshape(shape)
        np.testing.assert_array_equal(r[0, :, 0], ds["r"].values)
        q_ise = ds["ise"].sel(rate="q").values
        assert np.isfinite(q_ise).all()
        assert "spec_toml" in ds.attrs and json.loads(ds.attrs["config_json"])["n_time"] == 12


def test_no_complex_or_boolean_datasets_and_provenance(results):
    with h5py.File(results, "r") as f:
        kinds = set()
        f.visititems(lambda n, o: kinds.add(o.dtype.kind) if isinstance(o, h5py.Dataset) else 0)
        assert not kinds & {"c", "b"}
        for key in ("hafc_jax_version", "jax_version", "numpy_version", "git_commit", "spec_hash"):
            assert f.attrs[key]
        assert f.attrs["spec_toml"].startswith('\nname = "io"')
        assert f["ise"].chunks is not None


def test_results_reader(results):
    with Results(results) as res:
        assert res.shape == (4, 3, 2) and res.n == 24
        assert res.axis_names == ["gamma", "lam", "r", "seed"]
        assert "ise" in res.metric_names and "omega" in res.history_names
        assert res.component_labels("ise") == ["p", "q", "r"]
        assert res.component_labels("weights_direct_selected") == ["W[q,q]", "W[q,delta_e]"]
        h = res.history("omega", [5, 2, 5])
        np.testing.assert_array_equal(h[0], h[2])
        assert h.shape == (3, 4, 3)
        with pytest.raises(ResultsFileError, match="no metric 'nope'"):
            res.metric("nope")


def test_not_a_results_file(tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["a"] = 1
    with pytest.raises(ResultsFileError, match="not a hafc-jax sweep file"):
        Results(p)
    (tmp_path / "t.txt").write_text("hello")
    with pytest.raises(ResultsFileError, match="cannot read"):
        read_attr(tmp_path / "t.txt", "schema")
    with pytest.raises(ResultsFileError, match="not found"):
        Results(tmp_path / "missing.h5")


def test_metrics_only_sweep(tmp_path):
    spec = loads_spec(
        'name = "m"\nbase = "x"\n[grid]\ngamma = [0, 1]\n[output]\nhistories = false\n'
    )
    path = tmp_path / "m.h5"
    run_fake_sweep(path, spec)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert "history_omega" not in ds and "time" not in ds.dims
        assert ds.sizes["combination"] == 2


def test_a_running_sweep_can_be_inspected(tmp_path):
    """The writer runs in SWMR mode: another process reads the file while chunks stream in."""
    import subprocess
    import sys

    path = tmp_path / "live.h5"
    seen = []

    def simulate(config, params):
        if isinstance(params.gamma, np.ndarray) and np.any(params.gamma == 1000.0):
            code = (
                "from hafc_jax.io import Results\n"
                f"r = Results({str(path)!r})\n"
                "print(int(r.done.sum()), r.n)\n"
            )
            p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            seen.append(p.stdout.strip() or p.stderr[-300:])
        return fake_simulate_batch(config, params)

    run_fake_sweep(path, SPEC, sim=simulate, batch_size=6)
    # gamma = 1000 starts at combination 18, the 4th chunk of 6; chunk 3 is still pending
    # (written after chunk 4 is dispatched), so the reader sees 2 finished chunks
    assert seen == ["12 24"]


READER = """
import sys, time
from hafc_jax.io.hdf5 import _open_for_reading
print("ready", flush=True)
t0 = time.perf_counter()
with _open_for_reading(sys.argv[1]) as f:
    print(time.perf_counter() - t0, f["x"][3], flush=True)
"""


def test_a_reader_waits_for_a_writer_entering_swmr_mode(tmp_path):
    """A writer that has opened its file but not yet switched to SWMR mode (a resume, for a
    few milliseconds) makes HDF5 refuse every reader (errno 11): the reader waits for the
    switch instead of failing. Here the switch comes 0.3 s after the reader's first try."""
    import subprocess
    import sys
    import time

    path = tmp_path / "w.h5"
    with h5py.File(path, "w", libver="latest") as f:
        f["x"] = np.arange(4.0)
    writer = h5py.File(path, "r+", libver="latest")
    try:
        cmd = [sys.executable, "-c", READER, str(path)]
        reader = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert reader.stdout.readline().strip() == "ready"
        time.sleep(0.3)
        writer.swmr_mode = True
        out, err = reader.communicate(timeout=60)
    finally:
        writer.close()
    assert reader.returncode == 0, err
    waited, value = out.split()
    assert float(value) == 3.0
    assert float(waited) >= 0.25  # it was refused first, and waited
