"""`hafc report` in a real browser: Debian's headless Chromium driven by Playwright (.ci/run
installs the `chromium` package where it is missing; no skip). The page must load with no
console error, draw the map (non-blank pixels in the map's frame), redraw it when another
quantity is chosen (the cells then hold the file's values of that quantity), and show, for a
clicked cell, the combination at that grid position with the file's values (read with h5py).

Files: conftest's analysed linear-plant sweep (metrics, analysis, histories), the TEST-ONLY FAKE
sweep with a zip group, and a tune file written by the tuner's own writer."""

from __future__ import annotations

import io
import json
import shutil
import time

import h5py
import matplotlib.image
import numpy as np
import pytest
from playwright.sync_api import sync_playwright
from test_explore_dataset import SCENARIO_SPEC, write_tune_file
from test_io_hdf5 import SPEC
from test_sweep_fake import run_fake_sweep

from hafc_jax.cli.main import main

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# the flags this machine's closed network needs (no background connections, no sandbox as root)
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update",
        "--disable-sync"]  # fmt: skip
READY = """() => window.Bokeh && Bokeh.documents.length > 0
    && Bokeh.documents[0].get_model_by_name('cells') !== null
    && Bokeh.documents[0].get_model_by_name('cells').data.x.length > 0"""
# the page position of grid cell (x, y) of the map, and the map frame's box
CELL_PX = """([x, y]) => {
    const fig = Bokeh.documents[0].get_model_by_name('map');
    const v = Bokeh.index.find_one(fig);
    const r = v.canvas_view.el.getBoundingClientRect();
    const f = v.frame.bbox;
    return {px: r.left + v.frame.x_scale.compute(x), py: r.top + v.frame.y_scale.compute(y),
            box: [r.left + f.left, r.top + f.top, f.width, f.height]};
}"""


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def reports(tmp_path_factory, linear_analysed_sweep):
    d = tmp_path_factory.mktemp("report")
    fake = d / "fake.h5"
    run_fake_sweep(fake, SPEC, batch_size=5)
    tune = d / "tune.h5"
    write_tune_file(tune)
    with h5py.File(tune, "a") as f:  # a verification that raised the limit (cli._tune's record)
        f.attrs["verify"] = json.dumps(
            {"limits": {"min_delay_margin_s": 0.0525}, "spec_limits": {"min_delay_margin_s": 0.05},
             "rounds": []}
        )  # fmt: skip
    scenario = d / "scenario.h5"  # a [scenarios] list: the robust columns (issue 19)
    run_fake_sweep(scenario, SCENARIO_SPEC, batch_size=7)
    out = {}
    for name, src in (("linear", linear_analysed_sweep), ("fake", fake), ("tune", tune),
                      ("scenario", scenario)):  # fmt: skip
        html = d / f"{name}.html"
        assert main(["report", str(src), "-o", str(html)]) == 0
        out[name] = (src, html)
    return out


def _open(browser, html, asked=None):
    page = browser.new_page(viewport={"width": 1300, "height": 1400})
    if asked is not None:
        page.on("request", lambda r: asked.append(r.url))
    errors = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    t0 = time.perf_counter()
    page.goto(html.as_uri())
    return page, errors, t0


def _ready(browser, html, asked=None):
    """A fresh page of the report, once its script has drawn the map (``asked``: a list that
    gets the URL of every request the page makes)."""
    page, errors, t0 = _open(browser, html, asked)
    page.wait_for_function(READY, timeout=30_000)
    return page, errors, t0


def _map_pixels(page):
    box = page.evaluate(CELL_PX, [0, 0])["box"]
    png = page.screenshot(clip=dict(zip(("x", "y", "width", "height"), box, strict=True)))
    return matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3]


def _cell_values(page):
    return page.evaluate("() => Bokeh.documents[0].get_model_by_name('cells').data")


def test_the_page_loads_and_draws_the_map_with_no_console_error(browser, reports):
    for name in ("linear", "fake"):
        asked = []  # every request the page makes: the page alone (no network, no CDN)
        page, errors, t0 = _ready(browser, reports[name][1], asked)
        print(f"{name}: ready in {time.perf_counter() - t0:.2f} s")  # informative only
        img = _map_pixels(page)
        colours = np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)
        assert len(colours) >= 4, f"{name}: the map's frame is blank ({len(colours)} colours)"
        assert not errors, errors
        assert asked == [reports[name][1].as_uri()], asked
        page.close()


def test_another_quantity_redraws_the_map_with_the_files_values(browser, reports):
    src, html = reports["linear"]
    page, errors, _ = _ready(browser, html)
    before = _map_pixels(page)
    # the first <select> is the quantity (the page's first control)
    page.locator("select").first.select_option("hf_fraction")
    page.wait_for_function(
        "() => Bokeh.documents[0].get_model_by_name('map').title.text.startsWith('hf_fraction')"
    )
    cells = _cell_values(page)
    with h5py.File(src, "r") as f:
        hf = f["hf_fraction"][...]
    np.testing.assert_array_equal(np.array(cells["v"], float), hf[np.array(cells["combination"])])
    assert not np.array_equal(before, _map_pixels(page)), "the map did not change"
    assert not errors, errors
    page.close()


def test_a_scenario_files_worst_case_map_holds_the_max_over_its_scenarios(browser, reports):
    src, html = reports["scenario"]
    page, errors, _ = _ready(browser, html)
    page.locator("select").first.select_option("worst:ise:q")
    page.wait_for_function(
        "() => Bokeh.documents[0].get_model_by_name('map').title.text.startsWith('worst:ise:q')"
    )
    cells = _cell_values(page)
    with h5py.File(src, "r") as f:
        ise = f["ise"][:, 1]
        assert np.all(f["status"][...] == 0)
        n_s = f["scenario"].shape[0]
    worst = ise.reshape(-1, n_s).max(axis=1)  # every scenario ok: the largest pitch ISE
    combos = np.array(cells["combination"])
    np.testing.assert_array_equal(np.array(cells["v"], float), worst[combos // n_s])
    assert not errors, errors
    page.close()


def test_a_scenario_files_strip_shows_the_chosen_design_points_scenarios(browser, reports):
    # before a click: the starred best design point; after: the clicked one, every scenario's
    # value the file's own, the binding (largest pitch ISE, every run ok) ringed
    src, html = reports["scenario"]
    page, errors, _ = _ready(browser, html)
    with h5py.File(src, "r") as f:
        ise = f["ise"][:, 1]
        n_s = f["scenario"].shape[0]
    strip = "() => Bokeh.documents[0].get_model_by_name('strip').data"
    ring = "() => Bokeh.documents[0].get_model_by_name('strip_binding').data"
    page.wait_for_function(strip[6:] + ".v.length > 0")
    star = page.evaluate("() => Bokeh.documents[0].get_model_by_name('star').data")
    first = page.evaluate(strip)
    assert first["combination"][0] == star["combination"][0] // n_s * n_s
    for cell in ((1, 0), (0, 1)):
        at = page.evaluate(CELL_PX, list(cell))
        page.mouse.click(at["px"], at["py"])
        page.locator("div.cell").wait_for(timeout=10_000)
        c = int(page.locator("div.cell").get_attribute("data-combination"))
        page.wait_for_function(strip[6:] + f".combination[0] === {c // n_s * n_s}")
        got = page.evaluate(strip)
        d = c // n_s
        assert got["combination"] == list(range(d * n_s, (d + 1) * n_s))
        np.testing.assert_array_equal(np.array(got["v"], float), ise[d * n_s : (d + 1) * n_s])
        assert page.evaluate(ring)["x"] == [int(np.argmax(ise[d * n_s : (d + 1) * n_s]))]
    # another quantity redraws the strip of the same design point
    page.locator("select").first.select_option("hf_fraction")
    page.wait_for_function(
        "() => Bokeh.documents[0].get_model_by_name('strip_figure').title.text"
        ".startsWith('hf_fraction')"
    )
    with h5py.File(src, "r") as f:
        hf = f["hf_fraction"][d * n_s : (d + 1) * n_s]
    np.testing.assert_array_equal(np.array(page.evaluate(strip)["v"], float), hf)
    assert not errors, errors
    page.close()


@pytest.mark.parametrize("cell", [(2, 1), (0, 0), (1, 1)])
def test_a_clicked_cell_shows_that_combination_with_the_files_values(browser, reports, cell):
    src, html = reports["linear"]
    page, errors, _ = _ready(browser, html)
    at = page.evaluate(CELL_PX, list(cell))
    page.mouse.click(at["px"], at["py"])
    shown = page.locator("div.cell")
    shown.wait_for(timeout=10_000)
    c = int(shown.get_attribute("data-combination"))
    with h5py.File(src, "r") as f:
        gamma, mu = f["gamma"][...], f["mu"][...]
        want = np.flatnonzero((f["param_gamma_q"][...] == gamma[cell[0]])
                              & (f["param_mu_q"][...] == mu[cell[1]]))  # fmt: skip
        assert [c] == list(want), "the clicked cell shows another combination"
        values = shown.locator("td.v")
        assert values.count() > 20
        for k in range(values.count()):
            td = values.nth(k)
            name, v = td.get_attribute("data-name"), float(td.get_attribute("data-v"))
            base, _, rate = name.partition(":")
            if base in f:
                ds = f[base]
            else:  # an analysis field (prefixed where its name is a sweep's too)
                ds = f["analysis"][base.removeprefix("analysis_") if base not in f["analysis"]
                                   else base]  # fmt: skip
            if rate:  # the component by the file's own scale (p, q, r or the surfaces)
                labels = [x.decode() if isinstance(x, bytes) else str(x)
                          for x in ds.dims[1][0][...]]  # fmt: skip
                file_v = ds[c, labels.index(rate)]
            else:
                file_v = ds[c]
            assert v == file_v or (np.isnan(v) and np.isnan(file_v)), name
        # its histories: the pitch rate drawn is the file's, thinned as the page says
        hsel = page.evaluate("() => Bokeh.documents[0].get_model_by_name('hsel').data")
        q = np.array(hsel["omega:q"], float)
        np.testing.assert_array_equal(q, f["history_omega"][c, : len(q), 1])
        # and its commands and selected weights (issue 22: rates and commands, surfaces, weights)
        cmd_q, w_qq = hsel["command:q"], hsel["weights_direct_selected:W[q,q]"]
        np.testing.assert_array_equal(np.array(cmd_q, float), f["history_command"][c, : len(q), 1])
        w_file = f["history_weights_direct_selected"][c, : len(q), 0]
        np.testing.assert_array_equal(np.array(w_qq, float), w_file)
        # the command that reruns it: the base config and the combination's own values
        cmd = shown.locator("code").inner_text()
        assert cmd.startswith("hafc simulate ") and "--set" in cmd
        sets = dict(a.split("=", 1) for a in cmd.split(" --set ")[1:])
        assert set(sets) == {"gamma", "mu"}  # the grid's axes (groups: all three rates)
        for k, v in sets.items():
            assert float(v) == f[f"param_{k}_q"][c] == f[f"param_{k}_p"][c], k
    assert not errors, errors
    page.close()


def test_the_best_cell_follows_the_requirement(browser, reports):
    src, html = reports["linear"]
    page, errors, _ = _ready(browser, html)
    with h5py.File(src, "r") as f:
        ise = f["ise"][:, 1]
        dm = f["analysis/plant_delay_margin_s"][:, 1]
        ok = (f["done"][...] == 1) & (f["status"][...] == 0)
    for limit in (0.0, float(np.nanmedian(dm)), 1e9):
        page.locator("input").first.fill(repr(limit))
        page.locator("input").first.press("Enter")
        page.wait_for_timeout(300)
        star = page.evaluate("() => Bokeh.documents[0].get_model_by_name('star').data")
        keep = ok & (dm >= limit)
        if keep.any():
            assert star["combination"] == [int(np.flatnonzero(keep)[np.argmin(ise[keep])])]
        else:
            assert star["combination"] == []
    assert not errors, errors
    page.close()


def test_the_tune_report_draws_its_paths(browser, reports):
    page, errors, _ = _open(browser, reports["tune"][1])
    page.wait_for_function(
        "() => window.Bokeh && Bokeh.documents.length > 0"
        " && Bokeh.documents[0].get_model_by_name('paths') !== null"
    )
    page.wait_for_timeout(500)
    assert page.locator("text=best: gamma = 150").count() == 1
    # the constraint's quantity per iteration, with the spec's limit and the one in use
    spans = page.evaluate("""() => Bokeh.documents[0]
        .get_model_by_name('constraint:min_delay_margin_s').center
        .filter((r) => r.location !== undefined).map((r) => r.location)""")
    assert sorted(spans) == [0.05, 0.0525]
    with h5py.File(reports["tune"][0], "r") as f:
        q = f["iterates/quantities"][:, 0, 0]
    drawn = page.evaluate("""() => Bokeh.documents[0]
        .get_model_by_name('constraint:min_delay_margin_s').renderers[0].data_source.data.y""")
    np.testing.assert_array_equal(np.array(drawn, float), q)
    # issue 22: ln Gamma was drawn on a linear axis, J had no units; the iterates infeasible
    # under the limit in use (0.0525: all but iteration 5, margin 0.040 + 0.003 t) are rings
    paths = page.evaluate("""() => {
        const m = Bokeh.documents[0].get_model_by_name('paths');
        return {xtype: m.x_scale.type, xlabel: m.below[0].axis_label,
                ylabel: Bokeh.documents[0].get_model_by_name('objective').left[0].axis_label};
    }""")
    assert paths["xtype"] == "LogScale" and paths["xlabel"] == "Γ"
    assert "(rad/s)^2 s" in paths["ylabel"]
    with h5py.File(reports["tune"][0], "r") as f:
        x0 = f["iterates/x"][:, 0, 0]
    it0 = page.evaluate("""() => Bokeh.documents[0].get_model_by_name('iterates:0')
        .data_source.data""")
    np.testing.assert_allclose(np.array(it0["x"], float), np.exp(x0), rtol=1e-15)
    assert list(it0["feasible"]) == [0, 0, 0, 0, 0, 1]
    assert not errors, errors
    page.close()


def test_a_large_sweeps_histories_are_thinned_or_left_out_to_keep_the_page_small(
    reports, monkeypatch
):
    # the page's size for a sweep with many histories: at most MAX_HISTORY_VALUES numbers
    from hafc_jax.explore import report
    from hafc_jax.explore.dataset import open_sweep

    src, _ = reports["fake"]  # 24 combinations, 4 saved samples, rates, surfaces, 2 weights
    ds = open_sweep(src)
    cols, t = report._histories(ds, 24)
    assert len(t) == 4 and sum(v.size for v in cols.values()) == 24 * 4 * 8
    monkeypatch.setattr(report, "MIN_HISTORY_SAMPLES", 2)
    monkeypatch.setattr(report, "MAX_HISTORY_VALUES", 24 * 8 * 2)  # room for 2 samples a run
    cols, t = report._histories(ds, 24)
    assert len(t) == 2 and sum(v.size for v in cols.values()) <= report.MAX_HISTORY_VALUES
    q_file = ds["history_omega"].sel(rate="q").values.reshape(24, 4)
    np.testing.assert_array_equal(cols["omega:q"].reshape(24, 2), q_file[:, ::2])
    monkeypatch.setattr(report, "MAX_HISTORY_VALUES", 24 * 8)  # not even 2 samples: none
    cols, t = report._histories(ds, 24)
    assert cols == {} and len(t) == 0
