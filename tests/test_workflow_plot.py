"""Issue 11 items 1-2: `hafc plot` of analysis variables, scales, titles, names and refusals;
the main job's pipeline (two sweeps, the analysis, figures, the margin-keeping best) on a tiny
linear-plant grid (NASA's synthetic model: no trim), its best checked by brute force."""

from __future__ import annotations

import json
import types

import h5py
import numpy as np
import pytest

from hafc_jax.cli.main import main

pytest.importorskip("hafc_jax.closed_loop")

CONFIG = """
plant = "linear"
linear_model = "nasa_synthetic"
dt = 0.01
duration_s = 1.5
save_every = 5
direct = true
kp = [2.0, 3.0, 4.0]
ki = [2.5, 3.0, 1.5]
pe_window_s = [0.5, 1.5]
"""
GRID = "[grid]\ngamma = [0.0, 10.0, 1000.0]\nmu = [0.0, 0.5]\neta = [0.0, 0.1]\n"


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    d = tmp_path_factory.mktemp("wfplot")
    (d / "lin.toml").write_text(CONFIG)
    spec = d / "tiny.toml"
    spec.write_text(f'name = "tiny"\nbase = "lin.toml"\n{GRID}')
    out = d / "tiny.h5"
    assert main(["sweep", str(spec), "-o", str(out), "--no-progress"]) == 0
    assert main(["analyze", str(out)]) == 0
    return d, out


def _axes_of(png):
    from matplotlib.image import imread

    return imread(png).shape


def test_heatmap_of_an_analysis_variable(analysed, capsys):
    d, out = analysed
    code = main(
        ["plot", str(out), "--kind", "heatmap", "--metric", "plant_delay_margin_s:q",
         "--x", "gamma", "--y", "mu", "--select", "eta=0"]
    )  # fmt: skip
    assert code == 0
    png = capsys.readouterr().out.strip().splitlines()[-1]
    # named from the figure, beside the file
    assert png == str(d / "tiny.heatmap_plant_delay_margin_s-q_gamma_mu_eta-0.png")
    assert len(_axes_of(png)) == 3


def test_analysis_variable_values_title_and_scale(analysed):
    from hafc_jax.io import Results
    from hafc_jax.plotting.sweep_figures import figure

    _, out = analysed
    with h5py.File(out, "r") as f:
        dm = f["analysis/plant_delay_margin_s"][:, 1]
        eta, mu, gam = f["param_eta_q"][...], f["param_mu_q"][...], f["param_gamma_q"][...]
    with Results(out) as res:
        fig = figure(res, "metric", select_text=["eta=0,mu=0.5"], metric="plant_delay_margin_s:q")
        ax = fig.axes[0]
        x, y = ax.lines[0].get_data()
        keep = (eta == 0) & (mu == 0.5)
        order = np.argsort(gam[keep])
        np.testing.assert_allclose(x, gam[keep][order])
        np.testing.assert_allclose(y, dm[keep][order])  # the stored analysis, not a metric
        # the title names the selection (the fixed axes)
        assert "μ = 0.5" in ax.get_title() and "η = 0" in ax.get_title()
        # a fraction is drawn on a linear axis even when it spans decades
        fig = figure(res, "metric", select_text=["eta=0,mu=0"], metric="hf_fraction")
        assert fig.axes[0].get_yscale() == "linear"


def test_value_scale_rules():
    from hafc_jax.plotting.sweep_figures import value_scale

    assert value_scale("hf_fraction", [1e-4, 0.5]) == "linear"
    assert value_scale("ise:q", [1e-4, 0.5]) == "log"
    assert value_scale("ise:q", [0.1, 0.5]) == "linear"
    assert value_scale("plant_delay_margin_s:q", [0.0, 1.0]) == "linear"


def test_several_slices_are_refused(analysed, capsys):
    _, out = analysed
    code = main(["plot", str(out), "--kind", "heatmap", "--x", "gamma", "--y", "mu"])
    assert code == 2
    err = capsys.readouterr().err
    assert "several slices" in err and "eta" in err and "--select" in err
    assert len(err.strip().splitlines()) == 1


def test_unknown_variable_and_missing_component(analysed, capsys):
    _, out = analysed
    assert main(["plot", str(out), "--kind", "heatmap", "--metric", "plant_delay_margn_s:q",
                 "--select", "eta=0"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "did you mean 'plant_delay_margin_s:q'" in err  # the component kept
    assert main(["plot", str(out), "--kind", "heatmap", "--metric", "plant_delay_margin_s",
                 "--select", "eta=0"]) == 2  # fmt: skip
    assert "per rate axis" in capsys.readouterr().err


def test_a_misspelt_component_metric_is_matched_with_its_component(analysed, capsys):
    # issue 22: `--metric ise_q` (the tuning docs' name) suggested 'ise', not 'ise:q'
    _, out = analysed
    assert main(["plot", str(out), "--kind", "metric", "--metric", "ise_q", "--x", "gamma",
                 "--select", "mu=0,eta=0"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "did you mean 'ise:q'?" in err and len(err.strip().splitlines()) == 1


def test_a_selected_value_not_in_the_grid_lists_the_values_there_are(analysed, capsys):
    # issue 22: `--select gamma=5000` said only that nothing matched
    _, out = analysed
    assert main(["plot", str(out), "--kind", "metric", "--metric", "ise:q", "--x", "mu",
                 "--select", "gamma=5000,eta=0"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "no finished combination has gamma = 5000; gamma = 0, 10, 1000" in err
    assert len(err.strip().splitlines()) == 1


def test_all_inf_heatmap_is_an_error_not_a_blank(analysed, capsys):
    _, out = analysed
    with h5py.File(out, "r") as f:
        gm = f["analysis/lr_gain_margin"][...]
    assert np.all(np.isinf(gm[:, 1]))  # the learning-rate loop has no phase crossover here
    code = main(["plot", str(out), "--kind", "heatmap", "--metric", "lr_gain_margin:q",
                 "--select", "eta=0"])  # fmt: skip
    assert code == 2
    assert "is inf" in capsys.readouterr().err


def test_rootlocus_says_which_combination(analysed, capsys):
    _, out = analysed
    assert main(["plot", str(out), "--kind", "rootlocus", "--select", "mu=0.5,eta=0"]) == 0
    text = capsys.readouterr().out
    with h5py.File(out, "r") as f:
        g, mu, eta = f["param_gamma_q"][...], f["param_mu_q"][...], f["param_eta_q"][...]
    c = int(np.flatnonzero((mu == 0.5) & (eta == 0) & (g == 1000.0))[0])
    assert f"combination {c} (gamma = 1000, mu = 0.5, eta = 0)" in text
    assert "highest gamma" in text


def test_main_job_pipeline_and_its_best(analysed, capsys):
    from hafc_jax.cli._default_job import paths, run_default_job
    from hafc_jax.sweep import loads_spec

    d, _ = analysed
    curves = loads_spec(f'name = "c"\nbase = "{d / "lin.toml"}"\n[grid]\ngamma = [0.0, 100.0]\n')
    grid = loads_spec(
        f'name = "m"\nbase = "{d / "lin.toml"}"\n[grid]\ngamma = [0.0, 10.0, 100.0, 1000.0]\n'
        "mu = [0.0, 0.1, 1.0]\n[output]\nhistories = false\n"
    )
    out = d / "job" / "main.h5"
    args = types.SimpleNamespace(
        spec=None, output=str(out), resume=False, overwrite=False, batch_size=None, sets=[],
        no_progress=True, memory_cap=None, max_file_size=None,
    )  # fmt: skip
    required = 0.2
    from hafc_jax.cli._sweep import run

    assert run_default_job(args, run, curves, grid, delay_margin_s=required) == 0
    text = capsys.readouterr().out
    p = paths(out)
    for key in ("map", "curves", "time", "ise", "hf", "delay", "summary", "report"):
        assert p[key].is_file(), key
    page = p["report"].read_text()  # the map's report: self-contained (no script fetched)
    assert "<script src=" not in page and "Bokeh" in page and "main.h5" in page
    with h5py.File(p["map"], "r") as f:
        assert "analysis" in f and not any(k.startswith("history_") for k in f)
        ise, st = f["ise"][:, 1], f["status"][...]
        dm = f["analysis/plant_delay_margin_s"][:, 1]
        stable = f["analysis/plant_closed_loop_stable"][:, 1]
        gam, mu = f["param_gamma_q"][...], f["param_mu_q"][...]
    keep = (st == 0) & (stable == 1) & (dm >= required)
    assert 0 < keep.sum() < len(keep)  # the requirement decides something here
    c = int(np.flatnonzero(keep)[np.argmin(ise[keep])])
    summary = json.loads(p["summary"].read_text())
    b = summary["best_keeping_margin"]
    assert b["combination"] == c and b["gamma"] == gam[c] and b["mu"] == mu[c]
    assert b["predicted_delay_margin_s"] >= required
    assert summary["best_unconstrained"]["ise_q"] <= b["ise_q"]
    assert summary["run"]["duration_s"] == 1.5 and summary["run"]["grid"]["mu"] == [0, 0.1, 1]
    assert f"Gamma = {gam[c]:g}, mu = {mu[c]:g} (combination {c})" in text
    with h5py.File(p["map"], "r") as f:  # roll and yaw beside the ranked pitch (issue 22)
        assert (b["ise_p"], b["ise_r"]) == (f["ise"][c, 0], f["ise"][c, 2])
    assert f"(roll {b['ise_p']:.3g}, yaw {b['ise_r']:.3g})" in text
    assert "delay margin >= 200 ms" in text


def test_bode_and_nyquist_mark_the_stored_margins(analysed, capsys):
    from hafc_jax.io import Results
    from hafc_jax.plotting.loops import frequency_response
    from hafc_jax.plotting.sweep_figures import figure

    d, out = analysed
    sel = ["gamma=1000,mu=0.5,eta=0"]
    with h5py.File(out, "r") as f:
        g, mu, eta = f["param_gamma_q"][...], f["param_mu_q"][...], f["param_eta_q"][...]
        c = int(np.flatnonzero((g == 1000) & (mu == 0.5) & (eta == 0))[0])
        a = f["analysis"]
        wc = a["plant_gain_crossover_freq"][c, 1]
        pm = a["plant_phase_margin_deg"][c, 1]
        kp, ki, gg, cc = (a[k][c, 1] for k in ("kp", "ki", "g", "c"))
    # the plant-input loop in closed form (docs/analysis.md) with P of (16) from scipy
    import scipy.linalg

    P = scipy.linalg.solve_continuous_lyapunov(np.array([[0.0, ki], [-1.0, kp]]), np.eye(2))
    num = np.polyadd(np.polymul([kp, ki], [1.0, cc]), [gg * P[1, 1], gg * P[0, 1]])
    den = [1.0, cc, 0.0, 0.0]
    assert abs(frequency_response(num, den, [wc])[0]) == pytest.approx(1.0, rel=1e-9)
    with Results(out) as res:
        fig = figure(res, "bode", select_text=sel)
        assert f"PM {pm:.1f} deg" in fig.axes[0].get_title()
        marks = [ln.get_xdata() for ln in fig.axes[0].lines if len(ln.get_xdata()) == 2]
        assert any(np.allclose(x, [wc, wc]) for x in marks)
        # issue 22: the phase ran +90..+270 deg with the -180 deg line at the bottom: the
        # curve is now on the branch where the phase at the gain crossover is -180 + PM
        w_ph, ph = fig.axes[1].lines[0].get_data()
        ph_c = np.interp(np.log(wc), np.log(w_ph), ph)
        np.testing.assert_allclose(ph_c, -180.0 + pm, atol=0.05)
        fig = figure(res, "nyquist", select_text=sel)
        dot = [ln for ln in fig.axes[0].lines if ln.get_label().startswith("|L| = 1")][0]
        L = frequency_response(num, den, [wc])[0]
        np.testing.assert_allclose([dot.get_xdata()[0], dot.get_ydata()[0]], [L.real, L.imag])
    assert main(["plot", str(out), "--kind", "bode", "--select", sel[0]]) == 0
    text = capsys.readouterr().out
    assert f"bode: combination {c} " in text and text.strip().endswith(
        "plant_input_gamma-1000-mu-0.5-eta-0.png"
    )
    assert main(["plot", str(out), "--kind", "nyquist", "--select", "mu=0.5"]) == 2
    assert "several combinations" in capsys.readouterr().err


def test_a_history_figure_of_a_selection_names_it_in_its_title(analysed):
    # issue 22: `--select gamma=10000` gave a figure with no title and no Gamma on it
    from hafc_jax.io import Results
    from hafc_jax.plotting.sweep_figures import figure

    _, out = analysed
    with Results(out) as res:
        for kind in ("time", "weights"):
            fig = figure(res, kind, select_text=["gamma=1000,mu=0.5,eta=0"])
            title = fig.axes[0].get_title() or fig.get_suptitle()
            assert out.name in title and "Γ = " in title and "μ = 0.5" in title, title


def test_a_gain_margin_below_0_db_says_what_it_means():
    # issue 22: an unexplained "GM -31.9 dB" (a conditionally stable loop's gain reduction)
    from hafc_jax.plotting.loops import gm_text

    assert gm_text(10 ** (-31.9 / 20)) == "-31.9 dB (unstable if the gain falls 31.9 dB)"
    assert gm_text(10 ** (6.0 / 20)) == "6.0 dB" and gm_text(np.inf) == "inf"


def test_heatmaps_share_one_frame_one_tick_style_and_say_what_they_draw(analysed):
    # issue 22: the main job's two maps placed the same star at different x (their cell
    # extents differed with the colour-bar label), heatmap ticks mixed '0, 100, 1000, 10^4',
    # and a colour-bar label printed the raw name and formula
    from hafc_jax.io import Results
    from hafc_jax.plotting.metrics import tick_labels
    from hafc_jax.plotting.sweep_figures import figure

    _, out = analysed
    frames, stars = [], []
    with Results(out) as res:
        for metric in ("ise:q", "plant_delay_margin_s:q"):
            fig = figure(res, "heatmap", metric=metric, x="gamma", y="mu",
                         select_text=["eta=0"])  # fmt: skip
            fig.canvas.draw()
            ax = fig.axes[0]
            frames.append(tuple(np.round(ax.get_position().bounds, 6)))
            stars.append(ax.transData.transform((2, 1)))
            label = fig.axes[1].get_ylabel()
            assert "min_i" not in label and "PM_i" not in label, label
        assert label.startswith("predicted delay margin at the plant input, pitch rate q (s)")
    assert frames[0] == frames[1]
    np.testing.assert_allclose(stars[0], stars[1])
    assert tick_labels([0.0, 100.0, 1000.0, 1e4]) == ["0", "$10^{2}$", "$10^{3}$", "$10^{4}$"]
    assert tick_labels([0.0, 0.5, 2.0]) == ["0", "0.5", "2"]


def test_a_contour_of_another_quantity_on_a_heatmap(analysed, capsys):
    # issue 22: contours (e.g. the 50 ms margin line) on any heatmap
    from hafc_jax.io import Results
    from hafc_jax.plotting.sweep_figures import figure, heatmap_grid

    _, out = analysed
    with Results(out) as res, h5py.File(out, "r") as f:
        dm = f["analysis/plant_delay_margin_s"][:, 1]
        from hafc_jax.plotting.sweep_figures import select

        combos = select(res, [{"eta": 0.0}])
        _, _, grid, _ = heatmap_grid(res, combos, dm, "gamma", "mu")
        level = float(np.nanmean([np.nanmin(grid), np.nanmax(grid)]))
        fig = figure(res, "heatmap", metric="ise:q", x="gamma", y="mu", select_text=["eta=0"],
                     contour=f"plant_delay_margin_s:q={level}")  # fmt: skip
    (cs,) = [c for c in fig.axes[0].collections if hasattr(c, "levels")]
    assert list(cs.levels) == [level]
    verts = np.concatenate([s for s in cs.allsegs[0] if len(s)])
    for xv, yv in verts:  # each vertex lies where the margin (bilinear in cells) is the level
        j0, i0 = (
            min(int(np.floor(xv)), grid.shape[1] - 2),
            min(int(np.floor(yv)), grid.shape[0] - 2),
        )
        tx, ty = xv - j0, yv - i0
        g = grid[i0 : i0 + 2, j0 : j0 + 2]
        v = (g[0, 0] * (1 - tx) * (1 - ty) + g[0, 1] * tx * (1 - ty) + g[1, 0] * (1 - tx) * ty
             + g[1, 1] * tx * ty)  # fmt: skip
        assert v == pytest.approx(level, rel=1e-9)
    assert main(["plot", str(out), "--kind", "heatmap", "--select", "eta=0",
                 "--contour", "plant_delay_margin_s:q=99"]) == 2  # fmt: skip
    assert "is not crossed here" in capsys.readouterr().err
    assert main(["plot", str(out), "--kind", "metric", "--x", "gamma", "--select", "mu=0,eta=0",
                 "--contour", "0.05"]) == 2  # fmt: skip
    assert "--contour draws on a heatmap" in capsys.readouterr().err
