"""End to end with the real closed loop: `hafc sweep` on a tiny grid and a short horizon of the
shipped linear rate plant config (configs/linear_damaged_wing.toml), then `hafc inspect`,
`hafc plot`, `hafc paper` and `--resume`."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr

from hafc_jax.cli.main import main

pytest.importorskip("hafc_jax.closed_loop")

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
# The shipped linear-plant config on a short horizon (the doublet starts at 1 s).
TINY = f'base = "{LINEAR}"\n[overrides]\nduration_s = 1.5\ndirect = true\n'
GRID = "[grid]\ngamma = [0.0, 10.0, 1000.0]\n"


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    d = tmp_path_factory.mktemp("e2e")
    spec = d / "tiny.toml"
    spec.write_text('name = "tiny"\n' + TINY + GRID)
    out = d / "tiny.h5"
    code = main(["sweep", str(spec), "-o", str(out), "--batch-size", "2", "--no-progress"])
    assert code == 0
    return d, spec, out


def test_sweep_writes_every_combination(swept, capsys):
    _, _, out = swept
    with h5py.File(out, "r") as f:
        assert f["done"][...].all()
        for a in "pqr":  # the grid axis gamma sets the three axes alike
            np.testing.assert_array_equal(f[f"param_gamma_{a}"][...], [0.0, 10.0, 1000.0])
        assert (f["status"][...] == 0).all()
        assert np.isfinite(f["ise"][...]).all()
        cfg = json.loads(f.attrs["config_json"])
        assert cfg["plant"] == "linear" and cfg["direct"] is True and cfg["duration_s"] == 1.5
        assert f.attrs["config_path"] == str(LINEAR)
        n_t = f["time"].shape[0]
        assert f["history_omega"].shape == (3, n_t, 3)
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert ds.ise.sel(rate="q").shape == (3,)


def test_inspect_and_plot(swept, capsys, tmp_path):
    _, _, out = swept
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    assert "done: 3/3" in text and "status: ok 3" in text
    for kind in ("time", "weights", "metric"):
        png = tmp_path / f"{kind}.png"
        assert main(["plot", str(out), "--kind", kind, "-o", str(png)]) == 0
        assert png.read_bytes()[:4] == b"\x89PNG"


def test_resume_of_a_finished_sweep_runs_nothing(swept, capsys):
    _, spec, out = swept
    before = h5py.File(out, "r")["ise"][...]
    assert main(["sweep", str(spec), "-o", str(out), "--resume", "--no-progress"]) == 0
    assert "0 combinations run (3 already done)" in capsys.readouterr().out
    np.testing.assert_array_equal(h5py.File(out, "r")["ise"][...], before)


def test_resume_with_a_changed_override_is_refused(swept, capsys):
    _, spec, out = swept
    code = main(["sweep", str(spec), "-o", str(out), "--resume", "--set", "duration_s=1.0"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "nothing was changed" in err
    # issue 22: the refusal named "a different sweep spec or base config" for a --set
    assert "overrides.duration_s: 1.5 in the file, 1.0 now" in err


def test_bad_override_is_one_line(swept, capsys, tmp_path):
    _, spec, _ = swept
    code = main(["sweep", str(spec), "-o", str(tmp_path / "x.h5"), "--set", "colour=1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "colour" in err and "\n" not in err


def test_paper_runs_specs_and_draws_their_figures(swept, capsys, tmp_path):
    d, _, _ = swept
    sweeps = tmp_path / "sweeps"
    sweeps.mkdir()
    (sweeps / "figX_tiny.toml").write_text(
        'name = "tiny"\n' + TINY + GRID + '[[figure]]\nkind = "time"\nfile = "a_time.png"\n'
        '[[figure]]\nkind = "weights"\nfile = "a_weights.png"\nselect = "gamma=10;gamma=1000"\n'
        '[[figure]]\nkind = "metric"\nfile = "a_ise.png"\n'
        '[[figure]]\nkind = "rootlocus"\nfile = "a_locus.png"\nselect = "gamma=1000"\n'
    )
    argv = [
        "paper",
        "--sweeps",
        str(sweeps),
        "--out",
        str(tmp_path / "figs"),
        "--results-dir",
        str(tmp_path / "res"),
        "--batch-size",
        "2",
        "--no-progress",
    ]
    assert main(argv) == 0
    for name in ("a_time", "a_weights", "a_ise", "a_locus"):
        assert (tmp_path / "figs" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()
    assert main(argv) == 0  # the second call resumes: nothing re-simulated
    assert "0 run, 3 already done" in capsys.readouterr().out


def test_every_metric_and_history_output_is_a_dataset_labelled_by_its_declaration(swept):
    # issue 17 item 4: the writer takes units and long names from the observers' declarations
    from hafc_jax.closed_loop import Metrics
    from hafc_jax.metrics import HISTORY, METRICS

    _, _, out = swept
    with h5py.File(out, "r") as f:
        for name in Metrics._fields:
            assert f[name].attrs["units"] == METRICS[name].units, name
            assert f[name].attrs["long_name"] == METRICS[name].long_name, name
            assert f[name].shape == ((3, 3) if METRICS[name].per_axis else (3,)), name
        for o in HISTORY:  # and the history's outputs from theirs
            ds = f["time" if o.name == "t" else "history_" + o.name]  # t: the coordinate
            assert (ds.attrs["units"], ds.attrs["long_name"]) == (o.units, o.long_name), o.name
