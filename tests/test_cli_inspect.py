"""`hafc inspect` says how the runs were made and what the analysis predicts (issue 22: it
refused tune files, and on sweeps showed neither the horizon nor dt nor, after `hafc analyze`,
any margin). References: the config text of conftest's linear sweep, and the file's analysis
read with h5py."""

from __future__ import annotations

import h5py
import numpy as np
from conftest import LINEAR_SWEEP_CONFIG
from test_explore_dataset import write_tune_file

from hafc_jax.cli.main import main


def test_a_sweep_shows_its_step_horizon_and_predicted_margins(linear_analysed_sweep, capsys):
    assert "dt = 0.01" in LINEAR_SWEEP_CONFIG and "duration_s = 2.5" in LINEAR_SWEEP_CONFIG
    assert main(["inspect", str(linear_analysed_sweep)]) == 0
    out = capsys.readouterr().out
    assert "run: linear plant, laws direct, dt 0.01 s, horizon 2.5 s (250 steps)" in out
    with h5py.File(linear_analysed_sweep, "r") as f:
        dm = f["analysis/plant_delay_margin_s"][...]
    for k, r in enumerate("pqr"):
        v = dm[:, k][np.isfinite(dm[:, k])]
        want = f"  {r}: {v.min() * 1e3:.1f} / {np.median(v) * 1e3:.1f} / {v.max() * 1e3:.1f}"
        assert want in out, want
    assert "DM q, ms" in out


def test_a_tune_file_is_summarised(tmp_path, capsys):
    write_tune_file(tmp_path / "t.h5")
    assert main(["inspect", str(tmp_path / "t.h5")]) == 0
    out = capsys.readouterr().out
    assert "parameters: gamma (log), mu (lin)" in out
    assert "constraints: min_delay_margin_s 0.05" in out
    assert "iterations: 6 x 2 starts" in out
    assert "best: gamma = 150, mu = 0.15; J = 0.0001" in out


def test_analyze_prints_the_predicted_margins_not_only_eigenvalue_counts(
    linear_analysed_sweep, capsys
):
    # issue 22: `hafc analyze` printed eigenvalue counts only
    assert main(["analyze", str(linear_analysed_sweep)]) == 0
    out = capsys.readouterr().out
    with h5py.File(linear_analysed_sweep, "r") as f:
        dm = f["analysis/plant_delay_margin_s"][:, 1]
        stable = f["analysis/plant_closed_loop_stable"][...]
    v = dm[np.isfinite(dm)]
    assert f"  q: {v.min() * 1e3:.1f} / {np.median(v) * 1e3:.1f} / {v.max() * 1e3:.1f}" in out
    assert f"closed loop stable on every axis: {int((stable == 1).all(1).sum())} of 6" in out


def test_the_ranking_shows_every_axis_and_takes_axis_weights(linear_analysed_sweep, capsys):
    # issue 22: roll and yaw in every summary and ranking (axis weights)
    with h5py.File(linear_analysed_sweep, "r") as f:
        ise = f["ise"][...]
    for text, w in (("0,1,0", (0, 1, 0)), ("1,0,2", (1, 0, 2))):
        assert main(["inspect", str(linear_analysed_sweep), "-n", "6", "--weights", text]) == 0
        out = capsys.readouterr().out
        assert "ISE p" in out and "ISE q" in out and "ISE r" in out
        block = out.split("best by", 1)[1].splitlines()[2:8]
        ranked = [int(line.split()[0]) for line in block]
        assert ranked == list(np.argsort(ise @ np.asarray(w, float), kind="stable"))
    assert main(["inspect", str(linear_analysed_sweep), "--weights", "1,2"]) == 2
    assert "three non-negative numbers" in capsys.readouterr().err


def test_the_csv_table_holds_the_files_values(linear_analysed_sweep, tmp_path, capsys):
    # issue 22: a CSV export of a sweep's metrics table
    import csv

    out = tmp_path / "t.csv"
    assert main(["inspect", str(linear_analysed_sweep), "--csv", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    with h5py.File(linear_analysed_sweep, "r") as f:
        assert len(rows) == f["combination"].shape[0]
        for c, row in enumerate(rows):
            assert int(row["combination"]) == c
            assert float(row["gamma"]) == f["param_gamma_q"][c]  # the grid's axis gamma
            assert float(row["mu"]) == f["param_mu_q"][c]
            assert float(row["ise:q"]) == f["ise"][c, 1]
            assert float(row["hf_fraction"]) == f["hf_fraction"][c]
            assert int(float(row["status"])) == f["status"][c]
            want = f["analysis/plant_delay_margin_s"][c, 2]
            got = float(row["plant_delay_margin_s:r"])
            assert got == want or (np.isnan(got) and np.isnan(want))


def test_the_parquet_table_holds_the_files_values_bitwise(linear_analysed_sweep, tmp_path):
    # issue 22: a Parquet export of the same table, read back by pyarrow, equal to h5py's values
    import pyarrow.parquet as pq

    out = tmp_path / "t.parquet"
    assert main(["inspect", str(linear_analysed_sweep), "--parquet", str(out)]) == 0
    t = pq.read_table(out)
    with h5py.File(linear_analysed_sweep, "r") as f:
        n = f["combination"].shape[0]
        assert t.num_rows == n
        np.testing.assert_array_equal(t["combination"].to_numpy(), np.arange(n))
        np.testing.assert_array_equal(t["gamma"].to_numpy(), f["param_gamma_q"][...])
        np.testing.assert_array_equal(t["ise:q"].to_numpy(), f["ise"][:, 1])
        np.testing.assert_array_equal(t["hf_fraction"].to_numpy(), f["hf_fraction"][...])
        np.testing.assert_array_equal(t["status"].to_numpy(), f["status"][...])
        np.testing.assert_array_equal(
            t["plant_delay_margin_s:r"].to_numpy(), f["analysis/plant_delay_margin_s"][:, 2]
        )


def test_table_options_on_a_tune_file_are_refused_not_ignored(tmp_path, capsys):
    write_tune_file(tmp_path / "t.h5")
    assert main(["inspect", str(tmp_path / "t.h5"), "--csv", str(tmp_path / "t.csv")]) == 2
    assert "apply to sweep files" in capsys.readouterr().err
    assert not (tmp_path / "t.csv").exists()
    assert main(["inspect", str(tmp_path / "t.h5"), "--parquet", str(tmp_path / "t.pq")]) == 2
    assert "apply to sweep files" in capsys.readouterr().err
    assert not (tmp_path / "t.pq").exists()
