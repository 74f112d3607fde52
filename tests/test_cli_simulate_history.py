"""`hafc simulate --plot / --save` (issue 22): one run's time history as a figure and a CSV.
The CSV's pitch reference is checked against the reference model's closed form (first order,
ref_a = 2 /s, on the doublet's first half: 0.05 (1 - exp(-2 (t - 1)))); bad output paths are
refused before anything runs."""

from __future__ import annotations

import csv

import matplotlib.image
import numpy as np
import pytest

from hafc_jax.cli.main import main

CONFIG = """
plant = "linear"
dt = 0.01
duration_s = 2.5
save_every = 1
direct = true
gamma = 100.0
ref_a = [2.0, 2.0, 2.0]
doublet_start_s = 1.0
doublet_half_period_s = 2.0
doublet_amplitude = 0.05
"""


def test_plot_and_save_one_runs_history(tmp_path, capsys):
    cfg = tmp_path / "lin.toml"
    cfg.write_text(CONFIG)
    png, out = tmp_path / "run.png", tmp_path / "run.csv"
    assert main(["simulate", str(cfg), "--plot", str(png), "--save", str(out)]) == 0
    assert matplotlib.image.imread(png).shape[0] > 100
    rows = list(csv.DictReader(out.open()))
    t = np.array([float(r["t_s"]) for r in rows])
    ref_q = np.array([float(r["omega_ref_q_radps"]) for r in rows])
    on = (t > 1.0) & (t <= 2.5)
    np.testing.assert_allclose(ref_q[on], 0.05 * (1 - np.exp(-2.0 * (t[on] - 1.0))), atol=1e-6)
    assert np.all(ref_q[t <= 1.0] == 0.0)
    q = np.array([float(r["omega_q_radps"]) for r in rows])
    assert np.isfinite(q).all() and np.abs(q).max() > 0.01  # the aircraft followed


def test_bad_output_paths_are_refused_before_the_run(tmp_path, capsys):
    cfg = tmp_path / "lin.toml"
    cfg.write_text(CONFIG)
    for flag, path, words in (("--save", tmp_path / "no" / "x.csv", "does not exist"),
                              ("--plot", tmp_path / "x.nope", "figure format")):  # fmt: skip
        assert main(["simulate", str(cfg), flag, str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err and flag in err
    with pytest.raises(SystemExit):
        main(["simulate", "--save"])
