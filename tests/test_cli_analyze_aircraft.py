"""`hafc analyze` stores the aircraft's closed loop beside the paper's analysis (issue 20 item 2):
its fields over the surface / rate / mode scales with their long names; a wiring check (not a
reference: the references are tests/test_aircraft_loop.py's) that the file's numbers are the
library's for those runs, from the file's own parameters and couplings; `hafc inspect
--aircraft` and `hafc plot` reading them by surface."""

from __future__ import annotations

import json

import h5py
import numpy as np

from hafc_jax.analysis import aircraft_margins
from hafc_jax.cli.main import main
from hafc_jax.closed_loop import RunParams, loop_parts_of_runs, make_config
from hafc_jax.io import Results
from hafc_jax.io.analysis_store import read_analysis


def test_the_file_holds_the_aircraft_loop_by_surface(linear_analysed_sweep, capsys):
    path = linear_analysed_sweep
    fields, attrs = read_analysis(path)
    with h5py.File(path, "r") as f:
        ds = f["analysis/aircraft_inputs_delay_margin_s"]
        assert [x.decode() for x in ds.dims[1][0][...]] == ["aileron", "elevator", "rudder"]
        assert [x.decode() for x in f["analysis/aircraft_rates_delay_margin_s"].dims[1][0][...]
                ] == ["p", "q", "r"]  # fmt: skip
        assert "actuator input" in ds.attrs["long_name"]
    # wiring: the library's numbers for these runs from the file's parameters and g, c
    with Results(path) as res:
        cfg = make_config(json.loads(res.attr("config_json")))
        rp = RunParams(**{k: res.param(k) for k in RunParams._fields})
    g, c = fields["g"], fields["c"]
    parts, ok = loop_parts_of_runs(cfg, rp, g, c)
    want = aircraft_margins.analyse(parts)
    assert ok.all()
    np.testing.assert_array_equal(fields["aircraft_delay_margin_s"], want.delay_margin_s)
    np.testing.assert_array_equal(fields["aircraft_disk_margin"], want.disk.margin)
    assert main(["inspect", str(path), "--aircraft"]) == 0
    out = capsys.readouterr().out
    assert "| gamma | mu | status | paper DM q ms | DM all ms |" in out
    assert len([ln for ln in out.splitlines() if ln.startswith("| ") and "ok" in ln]) == 6


def test_plot_reads_an_aircraft_field_by_surface(linear_analysed_sweep, tmp_path, capsys):
    png = tmp_path / "m.png"
    metric = "aircraft_inputs_delay_margin_s"
    args = ["plot", str(linear_analysed_sweep), "--kind", "heatmap", "-o", str(png)]
    assert main([*args, "--metric", f"{metric}:rudder"]) == 0 and png.stat().st_size > 0
    assert main([*args, "--metric", f"{metric}:q"]) == 2
    assert "has aileron, elevator, rudder; got 'q'" in capsys.readouterr().err


def test_no_aircraft_leaves_the_fields_out_and_says_so(linear_analysed_sweep, tmp_path):
    import shutil

    path = tmp_path / "copy.h5"
    shutil.copy(linear_analysed_sweep, path)
    assert main(["analyze", str(path), "--no-aircraft"]) == 0
    fields, attrs = read_analysis(path)
    assert "plant_delay_margin_s" in fields
    assert not [k for k in fields if k.startswith("aircraft_")]
    assert "--no-aircraft" in attrs["aircraft_note"]


def test_a_run_without_finite_pe_levels_gets_no_loop_and_no_traceback(linear_analysed_sweep):
    with Results(linear_analysed_sweep) as res:
        cfg = make_config(json.loads(res.attr("config_json")))
        rp = RunParams(**{k: res.param(k)[:2] for k in RunParams._fields})
    g = np.array([[1.0, 1.0, 1.0], [np.nan, 1.0, 1.0]])
    parts, ok = loop_parts_of_runs(cfg, rp, g, np.zeros((2, 3)))
    assert ok.tolist() == [True, False]
    assert np.all(np.isfinite(parts.Ac))  # the stand-in row: analysable, its result discarded
    aircraft_margins.analyse(parts)
