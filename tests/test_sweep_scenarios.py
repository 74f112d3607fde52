"""Scenario sets in sweeps (issue 19, item 2): ``[scenarios]`` runs every design point in every
scenario, and the robust reductions (sweep/robust.py) equal NumPy's over an explicit sweep.

The same design x scenario combinations are swept twice with the real closed loop (linear
plant, 1 s): once with a ``[scenarios]`` list, once as plain grid axes (a zip group). The two
files' per-combination values are the same, and the reductions of the scenario file (worst,
weighted mean, weighted quantile, binding scenario, holds) equal those written here in plain
NumPy over the explicit file (1e-12), with a scenario whose condition does not trim (damage case
4 at 400 kt) excluded and named."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from hafc_jax.cli.main import main
from hafc_jax.io import Results
from hafc_jax.sweep import SpecError, loads_spec, robust
from hafc_jax.sweep.grid import expand

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
TOP = f"""name = "sc"
base = "{LINEAR}"
"""
HEAD = (
    TOP
    + """[overrides]
duration_s = 1.0
doublet_start_s = 0.1
doublet_half_period_s = 0.3
"""
)
CASES = [(0, 90.0), (4, 90.0), (4, 110.0), (6, 100.0), (4, 400.0)]  # the last does not trim
WEIGHTS = [1.0, 2.0, 1.0, 1.0, 1.0]
GAMMAS = [0.0, 300.0, 3000.0]
LEVEL = 0.75


def _scenario_spec() -> str:
    rows = ", ".join(f"{{damage_case = {k}, eas_kt = {e}}}" for k, e in CASES)
    return (HEAD + f"[grid]\ngamma = {GAMMAS}\n[scenarios]\nlist = [{rows}]\n"
            f"weights = {WEIGHTS}\nquantile = {LEVEL}\n")  # fmt: skip


def _explicit_spec() -> str:
    ks, es = [k for k, _ in CASES], [e for _, e in CASES]
    return (TOP + 'zip = [["damage_case", "eas_kt"]]\n' + HEAD.removeprefix(TOP)
            + f"[grid]\ngamma = {GAMMAS}\ndamage_case = {ks}\neas_kt = {es}\n")  # fmt: skip


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("scenarios")
    out = {}
    for name, text in (("scenarios", _scenario_spec()), ("explicit", _explicit_spec())):
        (d / f"{name}.toml").write_text(text)
        out[name] = d / f"{name}.h5"
        assert main(["sweep", str(d / f"{name}.toml"), "-o", str(out[name]), "--no-progress"]) == 0
    return out


def _numpy_reductions(v, status, weights, level, larger_better=False):
    """Per design row of ``v (D, S)``: the reductions written out with loops (trim failures
    dropped, divergence the worst)."""
    D, S = v.shape
    use = ~np.any(status == 3, axis=0)
    out = {k: np.zeros(D) for k in ("worst", "mean", "quantile")}
    out["binding"] = np.zeros(D, int)
    for d in range(D):
        sign = -1.0 if larger_better else 1.0
        bad = [np.inf if status[d, s] in (1, 2) else sign * v[d, s] for s in range(S)]
        idx = [s for s in range(S) if use[s]]
        b = max(idx, key=lambda s: (bad[s], -s))  # the first of the largest
        out["binding"][d] = b
        out["worst"][d] = sign * bad[b]
        w = np.array([weights[s] for s in idx]) / sum(weights[s] for s in idx)
        out["mean"][d] = sign * sum(wi * bad[s] for wi, s in zip(w, idx, strict=True))
        order = sorted(range(len(idx)), key=lambda i: bad[idx[i]])
        cum = 0.0
        for i in order:
            cum += w[i]
            if cum >= level - 1e-12:
                out["quantile"][d] = sign * bad[idx[i]]
                break
    return out, use


def test_the_scenarios_are_the_last_dimension_and_the_values_the_explicit_sweeps(files):
    with h5py.File(files["scenarios"], "r") as a, h5py.File(files["explicit"], "r") as b:
        for name in ("ise", "hf_fraction", "status", "param_damage_case", "param_eas_kt"):
            np.testing.assert_array_equal(a[name][...], b[name][...], err_msg=name)
        status = a["status"][...].reshape(len(GAMMAS), len(CASES))
    assert np.all(status[:, -1] == 3) and np.all(status[:, :-1] == 0)  # 400 kt: no trim


@pytest.mark.parametrize("metric", ["ise:q", "ise:p", "hf_fraction"])
def test_reductions_equal_numpy_over_the_explicit_sweep(files, metric):
    name, _, comp = metric.partition(":")
    with Results(files["explicit"]) as res:
        v = res.metric(name)
        v = v[:, "pqr".index(comp)] if comp else v
        st = res.metric("status")
    want, use = _numpy_reductions(v.reshape(3, 5), st.reshape(3, 5), WEIGHTS, LEVEL)
    with Results(files["scenarios"]) as res:
        layout = robust.file_layout(res)
        v2 = res.metric(name)
        v2 = v2[:, "pqr".index(comp)] if comp else v2
        got = robust.reduce(layout, v2, res.metric("status"), name)
    np.testing.assert_array_equal(robust.excluded(layout, st), ~use)
    for k in ("worst", "mean", "quantile"):
        np.testing.assert_allclose(got[k], want[k], rtol=1e-12, atol=0, err_msg=k)
    np.testing.assert_array_equal(got["binding"], want["binding"])
    np.testing.assert_array_equal(got["holds"], [1, 1, 1])


def test_a_margin_is_reduced_to_its_smallest_and_divergence_is_the_worst():
    # robust.reduce on its own: a larger-is-better quantity and a diverged scenario
    sc = loads_spec(HEAD + "[grid]\ngamma = [1.0, 2.0]\n[scenarios]\nseed = [0, 1, 2]\n")
    layout = robust.layout_of([{"dim": d.name} for d in expand(sc).dims], (2, 3), sc.scenarios)
    v = np.array([0.05, 0.02, 0.07, 0.04, 0.06, 0.08])
    st = np.array([0, 0, 0, 0, 1, 0])
    got = robust.reduce(layout, v, st, "plant_delay_margin_s")
    want, _ = _numpy_reductions(v.reshape(2, 3), st.reshape(2, 3), [1, 1, 1], 0.9, True)
    np.testing.assert_allclose(got["worst"], [0.02, -np.inf])
    for k in ("worst", "mean", "quantile", "binding"):
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    np.testing.assert_array_equal(got["holds"], [1, 0])


def test_the_sweep_names_the_excluded_scenario_and_the_robust_best(files, capsys):
    spec = Path(files["scenarios"]).with_suffix(".toml")
    assert (
        main(["sweep", str(spec), "-o", str(files["scenarios"]), "--resume", "--no-progress"]) == 0
    )
    out = capsys.readouterr().out
    assert (
        "excluded from the reductions (the condition does not trim): damage_case=4, eas_kt=400"
        in out
    )
    with Results(files["scenarios"]) as res:
        layout = robust.file_layout(res)
        red = robust.reduce(layout, res.metric("ise")[:, 1], res.metric("status"), "ise")
    best = int(np.argmin(red["worst"]))
    assert f"gamma={GAMMAS[best]:g}: worst {red['worst'][best]:.3g}" in out


@pytest.mark.parametrize(
    ("scenarios", "says"),
    [
        ("gamma = [1.0]", "also a [grid] axis"),
        ("damage_case = [0, 9]", "damage cases are 0"),
        ("damage_case = [0, 4]\nweights = [1.0]", "weights must be a list of 2"),
        ("damage_case = [0, 4]\nweights = [0.0, 0.0]", "must not all be 0"),
        ("dammage_case = [0]", "not a run parameter"),
        ("list = [{damage_case = 4}, {eas_kt = 90.0}]", "does not set"),
        ("list = [{damage_case = 4}, {damage_case = 4}]", "appears twice"),
        ("damage_case = [0]\nquantile = 2.0", "quantile must be a number in [0, 1]"),
        (  # refused before the product is made
            f"seed = {list(range(400))}\neas_kt = {[60.0 + 0.1 * i for i in range(300)]}",
            "120,000 scenarios, more than 100,000",
        ),
    ],
)
def test_bad_scenario_tables_are_one_line_errors(scenarios, says):
    with pytest.raises(SpecError, match=says.replace("[", r"\[").replace("]", r"\]")):
        loads_spec(HEAD + f"[grid]\ngamma = [1.0, 2.0]\n[scenarios]\n{scenarios}\n")


def test_the_robust_map_draws_the_reduction_and_analyze_runs_every_scenario(files, tmp_path):
    from hafc_jax.plotting.sweep_figures import FigureError, _metric_values, one_per_design

    path = files["scenarios"]
    with Results(path) as res:
        layout = robust.file_layout(res)
        combos = one_per_design(res, np.arange(res.n), "worst:ise:q")
        assert combos.tolist() == [0, 5, 10]  # the first scenario of each design point
        z, label = _metric_values(res, "worst:ise:q")
        assert label.startswith("worst of 4 scenarios")  # the one without a trim left out
        red = robust.reduce(layout, res.metric("ise")[:, 1], res.metric("status"), "ise")
        np.testing.assert_array_equal(z[combos], red["worst"])
    png = tmp_path / "worst.png"
    assert main(["plot", str(path), "--kind", "metric", "--metric", "worst:ise:q", "--x", "gamma",
                 "-o", str(png)]) == 0  # fmt: skip
    assert png.stat().st_size > 0
    # the analysis analyses every scenario's run; its margins reduce like the metrics
    assert main(["analyze", str(path)]) == 0
    with Results(path) as res:
        dm, _ = _metric_values(res, "plant_delay_margin_s:q")
        worst, _ = _metric_values(res, "worst:plant_delay_margin_s:q")
    used = dm.reshape(3, 5)[:, :4]  # the 400 kt scenario is excluded
    np.testing.assert_array_equal(worst.reshape(3, 5)[:, 0], used.min(axis=1))
    with Results(files["explicit"]) as res, pytest.raises(FigureError, match="no \\[scenarios\\]"):
        _metric_values(res, "worst:ise:q")


def test_the_robust_study_picks_from_the_analysed_file(files):
    # hafc study robust's comparison (studies/robust.py) on the analysed scenario file: the
    # single-case pick is the nominal scenario's lowest ISE meeting the requirement there, the
    # robust pick meets it in every trimmed scenario
    from hafc_jax.io.analysis_store import read_analysis
    from hafc_jax.studies import robust as study

    path = files["scenarios"]
    with h5py.File(path, "r") as f:
        analysed = "analysis" in f
    if not analysed:
        assert main(["analyze", str(path)]) == 0
    fields, _ = read_analysis(path)
    dm = fields["plant_delay_margin_s"][:, 1].reshape(3, 5)
    with h5py.File(path, "r") as f:
        ise = f["ise"][:, 1].reshape(3, 5)
        st = f["status"][...].reshape(3, 5)
    req = float(np.median(dm[:, :4]))  # a requirement some design points miss somewhere
    s = study.compare(path, min_delay_margin_s=req, nominal={"damage_case": 4.0, "eas_kt": 90.0})
    ok = (st == 0) & (dm >= req)
    single = [d for d in range(3) if ok[d, 1]]
    robust_set = [d for d in range(3) if ok[d, :4].all()]
    assert s["left_out"] == ["damage_case=4, eas_kt=400"]
    if single:
        g = GAMMAS[min(single, key=lambda d: ise[d, 1])]
        assert s["designs"]["single_case"]["design"]["gamma"] == g
    if robust_set:
        g = GAMMAS[min(robust_set, key=lambda d: ise[d, :4].max())]
        assert s["designs"]["robust"]["design"]["gamma"] == g
        assert s["designs"]["robust"]["violated_in"] == []
    assert single or robust_set
