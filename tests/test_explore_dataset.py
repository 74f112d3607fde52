"""`hafc_jax.open_sweep` / `open_tune`: the gridded dataset holds, at every grid cell, what the
flat file holds at that cell's combination. The reference is the file read with h5py alone: a
cell's coordinates must equal the combination's own `param_<axis>` values, and every value the
flat row (or the not-run fill where the row is not marked done).

Files: the TEST-ONLY FAKE sweep (a zip group, a scalar and a trailing dimension), the same sweep
interrupted part way (not-done rows), the same interrupted and then resumed, a real
`hafc sweep` + `hafc analyze` of the linear plant (conftest's `linear_analysed_sweep`: the
analysis group merged), and the main job's map file (``run_default_job`` on a small linear grid)."""

from __future__ import annotations

import itertools
import json

import h5py
import matplotlib
import numpy as np
import pytest
from test_io_hdf5 import SPEC  # a zip group (lam, r), a log axis with a 0, an integer axis
from test_sweep_fake import Interrupt, failing_simulate, run_fake_sweep

import hafc_jax
from hafc_jax.io import ResultsFileError

matplotlib.use("Agg")


SCENARIO_SPEC = SPEC.replace("seed = [0, 1]\n", "") + (
    "[scenarios]\nlist = [{damage_case = 1, seed = 5}, {damage_case = 2, seed = 6},"
    " {damage_case = 3, seed = 5}]\n"
)


@pytest.fixture(scope="module")
def files(tmp_path_factory, linear_analysed_sweep):
    d = tmp_path_factory.mktemp("explore")
    full = d / "full.h5"
    run_fake_sweep(full, SPEC, batch_size=5)
    partial = d / "partial.h5"
    with pytest.raises(Interrupt):
        run_fake_sweep(partial, SPEC, sim=failing_simulate(100.0), batch_size=4)
    scenario = d / "scenario.h5"  # issue 19: a [scenarios] list, the last dimension
    run_fake_sweep(scenario, SCENARIO_SPEC, batch_size=7)
    resumed = d / "resumed.h5"  # interrupted part way, then resumed to the end
    with pytest.raises(Interrupt):
        run_fake_sweep(resumed, SPEC, sim=failing_simulate(100.0), batch_size=4)
    run_fake_sweep(resumed, SPEC, batch_size=4, resume=True)
    return {"full": full, "partial": partial, "linear": linear_analysed_sweep,
            "scenario": scenario, "resumed": resumed,
            "main_job": _main_job_map(d, linear_analysed_sweep)}  # fmt: skip


def _main_job_map(d, linear_sweep):
    """The main job's map file (``run_default_job``: a sweep, then the analysis written into
    it), on a 3 x 2 linear-plant grid with a short horizon."""
    import types

    from hafc_jax.cli._default_job import run_default_job
    from hafc_jax.cli._sweep import run
    from hafc_jax.sweep import loads_spec

    base = linear_sweep.parent / "lin.toml"
    curves = loads_spec(f'name = "c"\nbase = "{base}"\n[grid]\ngamma = [0.0]\n')
    grid = loads_spec(f'name = "m"\nbase = "{base}"\n[grid]\ngamma = [0.0, 10.0, 100.0]\n'
                      "mu = [0.0, 0.5]\n[output]\nhistories = false\n")  # fmt: skip
    out = d / "job" / "main.h5"
    args = types.SimpleNamespace(
        spec=None, output=str(out), resume=False, overwrite=False, batch_size=None, sets=[],
        no_progress=True, memory_cap=None, max_file_size=None,
    )  # fmt: skip
    assert run_default_job(args, run, curves, grid) == 0
    return out


def _flat(path):
    """Every per-combination dataset of the file (root and analysis group), by h5py alone."""
    out = {}
    with h5py.File(path, "r") as f:
        n = f["combination"].shape[0]
        grid = json.loads(f.attrs["grid_json"])

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.ndim and obj.shape[0] == n:
                if name not in ("combination",) and not name.endswith("/combination"):
                    out[name] = obj[...]

        f.visititems(visit)
    return out, grid


def _cell_of(ds, grid, c, flat, done):
    """The grid cell of combination c: found from its parameter values (not from its number)
    where the row is written; a row not run has none, and is placed by the documented C order."""
    dims = [g["dim"] if len(g["axes"]) > 1 else g["axes"][0] for g in grid]
    if not done:
        shape = [int(g["size"]) for g in grid]
        return dict(zip(dims, (int(i) for i in np.unravel_index(c, shape)), strict=True))
    cell = {}
    for g in grid:
        axes = g["axes"]
        dim = g["dim"] if len(axes) > 1 else axes[0]
        hits = np.ones(ds.sizes[dim], bool)
        for a in axes:  # a per-axis group's axis (gamma) is stored as its members' columns
            col = f"param_{a}" if f"param_{a}" in flat else f"param_{a}_q"
            hits &= ds[a].values == flat[col][c]
        (i,) = np.flatnonzero(hits)
        cell[dim] = int(i)
    return cell


@pytest.mark.parametrize("which", ["full", "partial", "linear", "scenario", "resumed", "main_job"])
def test_every_value_is_the_flat_files_at_the_same_combination(files, which):
    path = files[which]
    flat, grid = _flat(path)
    ds = hafc_jax.open_sweep(path).load()
    done = flat["done"].astype(bool)
    if which == "partial":
        assert 0 < done.sum() < done.size
    if which in ("resumed", "main_job"):
        assert done.all()
    if which == "main_job":
        assert "analysis/plant_delay_margin_s" in flat
    names = {"done": "done"}
    taken = set(ds.coords) | {n for n in flat if "/" not in n}
    for name in flat:
        var = name.replace("analysis/", "")
        if name.startswith("analysis/") and var in taken:
            var = f"analysis_{var}"
        if name.startswith("index_"):
            continue  # the gridded dataset's own positions
        names[name] = var
    assert set(names.values()) - {"done"} <= set(ds.data_vars)
    n_checked = 0
    for c in range(done.size):
        cell = _cell_of(ds, grid, c, flat, done[c])
        for h5name, var in names.items():
            got = ds[var].isel(cell).values
            want = flat[h5name][c]
            if h5name == "done":
                assert bool(got) == done[c]
                continue
            if not done[c]:
                fill = {"f": np.nan, "i": -1, "u": 0}[np.asarray(want).dtype.kind]
                want = np.full(np.shape(want), fill)
            np.testing.assert_array_equal(got, want, err_msg=f"{var} at combination {c}")
            n_checked += 1
    assert n_checked >= done.size * 5


def test_dimensions_coordinates_and_units(files):
    ds = hafc_jax.open_sweep(files["full"])
    assert ds["ise"].dims == ("gamma", "zip_lam_r", "seed", "rate")
    assert ds["history_omega"].dims == ("gamma", "zip_lam_r", "seed", "time", "rate")
    np.testing.assert_array_equal(ds["gamma"].values, [0.0, 10.0, 100.0, 1000.0])
    np.testing.assert_array_equal(ds["r"].values, [0.0, 0.0, 1e4])
    assert list(ds["rate"].values) == ["p", "q", "r"]
    assert ds["history_omega"].attrs["units"] == "rad/s"
    # issue 22: the metrics and run parameters carry units and long names (CF attributes)
    assert ds["ise"].attrs["units"] == "(rad/s)^2 s" and "squared" in ds["ise"].attrs["long_name"]
    assert ds["hf_fraction"].attrs["units"] == "1"
    assert ds["done"].dtype == bool
    assert ds.attrs["name"] == "io"
    lin = hafc_jax.open_sweep(files["linear"])
    assert lin["ise"].dims == ("gamma", "mu", "rate")
    dm = lin["plant_delay_margin_s"]
    assert dm.dims == ("gamma", "mu", "rate") and dm.attrs["long_name"].startswith("delay margin")
    assert lin["analysis_gamma"].dims == ("gamma", "mu", "rate")  # the analysis' own copy
    assert lin["param_gamma_q"].attrs["long_name"] == "direct learning rate (q axis)"
    assert lin["param_delay_s"].attrs["units"] == "s"
    assert not hafc_jax.open_sweep(files["full"], histories=False).keys() & {"history_omega"}


def test_every_metric_is_labelled_once_in_the_registry():
    from hafc_jax.closed_loop import Metrics
    from hafc_jax.parameters import METRICS

    assert set(METRICS) == set(Metrics._fields)
    assert all(units and text for units, text in METRICS.values())


def test_lazy_selections_equal_the_loaded_values(files):
    ds = hafc_jax.open_sweep(files["partial"])
    loaded = ds.load()
    lazy = hafc_jax.open_sweep(files["partial"])
    for sel in (
        {"rate": "q"},
        {"gamma": [1000.0, 0.0], "seed": 1},
        {"zip_lam_r": slice(None, None, -1), "rate": ["r", "p"]},
    ):
        for v in ("ise", "status", "history_omega", "param_gamma"):
            s = {k: x for k, x in sel.items() if k in lazy[v].dims}
            np.testing.assert_array_equal(lazy[v].sel(s).values, loaded[v].sel(s).values)
    for idx in itertools.product(range(4), range(3), range(2)):
        one = lazy["hf_fraction"].isel(gamma=idx[0], zip_lam_r=idx[1], seed=idx[2]).values
        np.testing.assert_array_equal(one, loaded["hf_fraction"].values[idx])


def test_the_documented_map_plot_draws(files):
    ds = hafc_jax.open_sweep(files["linear"])
    art = ds.ise.sel(rate="q").plot()
    assert art.get_array().size == 6


def test_a_file_that_is_not_a_sweep_is_one_error(tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["a"] = [1]
    with pytest.raises(ResultsFileError, match="not a hafc-jax sweep file"):
        hafc_jax.open_sweep(p)
    with pytest.raises(ResultsFileError, match="not a tune file"):
        hafc_jax.open_tune(p)


def write_tune_file(path, n_iter=6, n_start=2):
    """A tune file written by the tuner's own writer from known rows (two parameters, one
    constrained quantity, an objective map): what open_tune must give back."""
    from types import SimpleNamespace

    from hafc_jax.io.tune_store import TuneWriter

    spec = SimpleNamespace(
        source_toml="# synthetic", name="synthetic", names=("gamma", "mu"), coords=("log", "lin"),
        quantities=lambda: ["delay_margin_s"],
        tune=SimpleNamespace(constraints={"min_delay_margin_s": 0.05}, method="sqp",
                             optimizer="sqp"),
    )  # fmt: skip
    rng = np.random.default_rng(7)
    rows = []
    with TuneWriter(path, spec) as w:
        for t in range(n_iter):
            x = np.stack([np.log(100.0) + 0.1 * t + rng.normal(size=n_start) * 0.01,
                          0.1 + 0.01 * t + np.arange(n_start) * 0.02], axis=-1)  # fmt: skip
            row = {
                "x": x, "params": np.stack([np.exp(x[:, 0]), x[:, 1]], -1),
                "objective": 1e-3 / (1 + t) + rng.random(n_start) * 1e-5,
                "quantities": 0.04 + 0.003 * t + np.zeros((n_start, 1)),
                "violation": np.zeros((n_start, 1)), "lagrangian": rng.random(n_start),
                "grad_norm": rng.random(n_start), "status": np.zeros(n_start, np.int32),
                "feasible": np.arange(n_start) % 2 == 0, "multipliers": np.zeros((n_start, 1)),
                "seconds": np.float64(0.1 * t),
            }  # fmt: skip
            w.append(row)
            rows.append(row)
        xs, ys = np.linspace(4, 6, 5), np.linspace(0.05, 0.3, 4)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        w.write_map({"x": xs, "y": ys, "objective": 1e-4 * (1 + X + Y), "feasible": Y > 0.1})
        w.write_json("best", {"iteration": n_iter - 1, "start": 0, "objective": 1e-4,
                              "params": {"gamma": 150.0, "mu": 0.15}})  # fmt: skip
    return rows, {"x": xs, "y": ys, "objective": 1e-4 * (1 + X + Y), "feasible": Y > 0.1}


def test_open_tune_gives_back_the_rows_the_tuner_wrote(tmp_path):
    rows, m = write_tune_file(tmp_path / "t.h5")
    ds = hafc_jax.open_tune(tmp_path / "t.h5")
    assert ds.sizes["iteration"] == 6 and ds.sizes["start"] == 2
    assert list(ds["parameter"].values) == ["gamma", "mu"]
    assert ds["x"].dims == ("iteration", "start", "parameter")
    assert ds["quantities"].dims == ("iteration", "start", "quantity")
    for t, row in enumerate(rows):
        for k in ("x", "params", "objective", "quantities", "violation", "seconds"):
            np.testing.assert_array_equal(ds[k].isel(iteration=t).values, row[k])
        np.testing.assert_array_equal(ds["feasible"].isel(iteration=t).values, row["feasible"])
    np.testing.assert_array_equal(ds["map_objective"].values, m["objective"])
    assert ds["map_objective"].dims == ("map_x", "map_y")
    np.testing.assert_array_equal(ds["map_x"].values, m["x"])
    assert json.loads(ds.attrs["best"])["params"]["gamma"] == 150.0
