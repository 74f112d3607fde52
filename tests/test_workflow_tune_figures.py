"""A tune file's figure and printout say what the verification did (issue 22: `hafc tune` hid
it: nothing said the limit was raised after a failed check, the plot's constraint line stayed
at the spec's limit; `hafc plot out/tune.h5` wrote `out/tune.time.png`; ln Gamma on a linear
axis; J without units). Data: a tune file written by the tuner's own writer from known rows."""

from __future__ import annotations

import json

import h5py
import numpy as np
from test_explore_dataset import write_tune_file

from hafc_jax.cli._tune import verify_lines
from hafc_jax.cli.main import main

VERIFY = {
    "rounds": [
        {"limit": 0.05, "params": {"gamma": 150.0, "mu": 0.15}, "stable": False, "iteration": 5},
        {"limit": 0.0525, "params": {"gamma": 140.0, "mu": 0.16}, "stable": True, "iteration": 6},
    ],
    "limits": {"min_delay_margin_s": 0.0525},
    "spec_limits": {"min_delay_margin_s": 0.05},
}


def test_the_verification_is_printed_round_by_round():
    lines = verify_lines(VERIFY)
    assert "verify 1: best under a predicted margin >= 0.05 s" in lines[0]
    assert "NOT stable" in lines[0] and "is stable" in lines[1]
    assert "in use is 0.0525 (the spec's 0.05)" in lines[2]


def test_the_tune_figure_draws_the_limit_in_use_on_log_axes(tmp_path, capsys):
    path = tmp_path / "tune.h5"
    write_tune_file(path)
    with h5py.File(path, "a") as f:
        f.attrs["verify"] = json.dumps(VERIFY)
    assert main(["plot", str(path)]) == 0
    assert (tmp_path / "tune.tune.png").is_file() and not (tmp_path / "tune.time.png").exists()
    named = tmp_path / "x.tune.h5"  # hafc tune's default name: x.tune.png, not x.tune.tune.png
    path.rename(named)
    assert main(["plot", str(named)]) == 0
    assert (tmp_path / "x.tune.png").is_file() and not (tmp_path / "x.tune.tune.png").exists()
    named.rename(path)
    from hafc_jax.io.tune_store import read_tune
    from hafc_jax.plotting.tuning import tune_figure

    fig = tune_figure(read_tune(path))
    j_ax, c_ax, paths = fig.axes[0], fig.axes[1], fig.axes[2]
    assert "(rad/s)" in j_ax.get_ylabel()
    flat = [ln.get_ydata() for ln in c_ax.lines if len(set(np.ravel(ln.get_ydata()))) == 1]
    levels = sorted(round(float(y[0]), 6) for y in flat)
    assert levels == [0.05, 0.0525]
    assert paths.get_xscale() == "log" and paths.get_xlabel() == "Γ"
    # the paths are drawn in Gamma itself: the first start's first point is exp(x)
    with h5py.File(path, "r") as f:
        x0 = f["iterates/x"][0, 0]
    xs = [ln.get_xdata() for ln in paths.lines if len(ln.get_xdata()) > 2]
    np.testing.assert_allclose(xs[0][0], np.exp(x0[0]))


def test_iterates_infeasible_under_the_limit_in_use_are_marked_with_or_without_a_map(tmp_path):
    # issue 22: the star sat above lower-J iterates that looked feasible (the raised limit made
    # them infeasible), and without `map` the paths panel had neither map nor boundary nor hint
    from hafc_jax.io.tune_store import read_tune
    from hafc_jax.plotting.tuning import tune_figure

    path = tmp_path / "tune.h5"
    write_tune_file(path)  # the margin is 0.040 + 0.003 t at iteration t = 0..5, two starts
    with h5py.File(path, "a") as f:
        f.attrs["verify"] = json.dumps(VERIFY)  # 0.0525 in use: only t = 5 is feasible
        del f["map"]
    fig = tune_figure(read_tune(path))
    j_ax, paths = fig.axes[0], fig.axes[2]
    (rings,) = [ln for ln in j_ax.lines if ln.get_label() == "infeasible (limits in use)"]
    assert sorted(rings.get_xdata().tolist()) == sorted([0, 1, 2, 3, 4] * 2)
    hollow = [ln for ln in paths.lines if ln.get_marker() == "o" and ln.get_mfc() == "none"]
    assert sum(len(ln.get_xdata()) for ln in hollow) == 10
    assert "map = n" in paths.get_title()
