"""`hafc analyze` end to end: a real `hafc sweep` of the linear plant (tiny grid, short horizon),
then the analysis group checked against the paper's polynomial (36) with P from scipy, against
direct calls of the analysis, and for atomic replacement and xarray compatibility."""

from __future__ import annotations

import hashlib

import h5py
import numpy as np
import pytest
import scipy.linalg
import xarray as xr

from hafc_jax.cli.main import main

pytest.importorskip("hafc_jax.closed_loop")

CONFIG = """
plant = "linear"
dt = 0.01
duration_s = 1.5
save_every = 5
direct = true
kp = [2.0, 3.0, 4.0]
ki = [2.5, 3.0, 1.5]
pe_window_s = [0.5, 1.5]
"""


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    d = tmp_path_factory.mktemp("analyze")
    (d / "lin.toml").write_text(CONFIG)
    spec = d / "tiny.toml"
    spec.write_text(
        'name = "tiny"\nbase = "lin.toml"\n[grid]\ngamma = [0.0, 10.0, 1000.0]\nmu = [0.0, 0.5]\n'
    )
    out = d / "tiny.h5"
    assert main(["sweep", str(spec), "-o", str(out), "--no-progress"]) == 0
    before = _root_digest(out)
    assert main(["analyze", str(out)]) == 0
    return out, before


def _root_digest(path):
    h = hashlib.sha256()
    with h5py.File(path, "r") as f:
        for k in sorted(f):
            if isinstance(f[k], h5py.Dataset):
                h.update(k.encode())
                v = f[k][...]
                h.update(repr(v.tolist()).encode() if v.dtype == object else v.tobytes())
    return h.hexdigest()


def _paper_roots(kp, ki, gamma, mu, alpha0, gamma_pe):
    """Roots of (36) with P12, P22 from scipy's Lyapunov solution of (16) (Q = I)."""
    K = np.array([[0.0, -1.0], [ki, kp]])
    P = scipy.linalg.solve_continuous_lyapunov(K.T, np.eye(2))  # K^T P + P K = I
    p12, p22 = P[0, 1], P[1, 1]
    mg = mu * gamma_pe
    coeffs = [1.0, kp + gamma * mg, ki + gamma * (mg * kp + alpha0 * p22),
              gamma * (mg * ki + alpha0 * p12)]  # fmt: skip
    return np.roots(coeffs)


def test_eigenvalues_are_the_roots_of_eq36_with_the_measured_pe(analysed):
    out, _ = analysed
    with h5py.File(out, "r") as f:
        g = f["analysis"]
        gam, mu = f["param_gamma_q"][...], f["param_mu_q"][...]
        for stem in ("gamma", "mu"):  # the grid's axis gamma set the three axes alike
            for a in "pr":
                np.testing.assert_array_equal(f[f"param_{stem}_{a}"][...], f[f"param_{stem}_q"])
        a0, gs = f["pe_alpha0"][...], f["pe_gamma"][...]
        re, im = g["eig_real"][...], g["eig_imag"][...]
        assert g.attrs["law"] == "direct"
        assert g["eig_real"].attrs["equation"] == "(31), (61), (72)"
        assert g["alpha0"].attrs["equation"] == "(30)"
        np.testing.assert_allclose(g["alpha0"][...], a0)
        gamma_norm = np.sqrt(np.sum(gs**2, axis=1))  # upper bound of sup ||e^T P b||
        np.testing.assert_allclose(g["gamma_pe"][...], np.repeat(gamma_norm[:, None], 3, 1))
    assert np.all(a0 > 0) and np.all(np.isfinite(a0))
    kp, ki = (2.0, 3.0, 4.0), (2.5, 3.0, 1.5)
    for n in range(len(gam)):
        for i in range(3):
            ref = np.sort_complex(
                _paper_roots(kp[i], ki[i], gam[n], mu[n], a0[n, i], gamma_norm[n])
            )
            got = np.sort_complex(re[n, i] + 1j * im[n, i])
            np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-10)


def test_matches_a_direct_call_and_keeps_the_inputs(analysed):
    from hafc_jax.analysis import Inputs, analyze_batch

    out, _ = analysed
    with h5py.File(out, "r") as f:
        g = f["analysis"]
        gam = f["param_gamma_q"][...][:, None]
        mu = f["param_mu_q"][...][:, None]
        direct = analyze_batch(Inputs(
            np.array([[2.0, 3.0, 4.0]]), np.array([[2.5, 3.0, 1.5]]), gam, mu, 0.0, 0.0,
            g["alpha0"][...], g["alpha1"][...], g["gamma_pe"][...]), "direct",
        )  # fmt: skip
        for k in ("eig_real", "eig_imag", "plant_delay_margin_s", "lr_phase_margin_deg",
                  "direct_fast_ki_bar", "radius_exact", "kp", "ki", "mu"):  # fmt: skip
            np.testing.assert_allclose(g[k][...], direct[k], rtol=1e-12, equal_nan=True)
        np.testing.assert_array_equal(g["kp"][0], [2.0, 3.0, 4.0])
        assert g["plant_closed_loop_stable"].dtype == np.int8


def test_sweep_root_locus_uses_the_pe_levels_hafc_analyze_stores(analysed):
    # The root-locus-from-sweep figure and `hafc analyze` (default gamma mode) must see the
    # same PE levels: gamma_pe is the norm bound sqrt(sum_i s_i^2) of the per-axis sups
    # (analysis/excitation.py), not the pitch axis's own sup.
    from hafc_jax.io import Results
    from hafc_jax.plotting.sweep_rootlocus import rootlocus_inputs

    out, _ = analysed
    with Results(out) as res:
        combos = np.flatnonzero(res.param("mu") == 0.5)
        law, c, kp, ki, params = rootlocus_inputs(res, combos)
        sups = np.asarray(res.metric("pe_gamma")[c], float)
    assert law == "direct" and (kp, ki) == (3.0, 3.0)
    with h5py.File(out, "r") as f:
        g = f["analysis"]
        assert g.attrs["gamma_mode"] == "norm"
        assert f["param_gamma_q"][c] == 1000.0 and f["param_mu_q"][c] == 0.5
        np.testing.assert_allclose(params["gamma_pe"], np.sqrt(np.sum(sups**2)), rtol=1e-12)
        assert params["gamma_pe"] > sups[1]  # the pitch sup alone would be the lower bound
        # the analysis group is indexed by combination (NaN where not analysed)
        np.testing.assert_allclose(params["gamma_pe"], g["gamma_pe"][c, 1], rtol=1e-12)
        np.testing.assert_allclose(params["alpha0"], g["alpha0"][c, 1], rtol=1e-12)
        assert params["mu"] == 0.5


def test_opens_with_xarray_root_and_group(analysed):
    out, _ = analysed
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert ds.ise.sel(rate="q").shape == (6,)
    with xr.open_dataset(out, engine="h5netcdf", group="analysis") as an:
        assert an.eig_imag.dims == ("combination", "rate", "root")
        assert an.charpoly.dims == ("combination", "rate", "coef")
        assert an.eig_real.sel(rate="q").shape == (6, 3)


def test_rerun_replaces_and_never_touches_the_sweep(analysed):
    out, before = analysed
    with h5py.File(out, "a") as f:  # an interrupted earlier run left a half-written group
        f.create_group("analysis_tmp").create_dataset("junk", data=[1.0])
        f["analysis"]["eig_real"][0, 0, 0] = 123.0
    assert main(["analyze", str(out), "--gamma-mode", "per_axis"]) == 0
    assert _root_digest(out) == before
    with h5py.File(out, "r") as f:
        assert "analysis_tmp" not in f
        g = f["analysis"]
        assert g.attrs["gamma_mode"] == "per_axis"
        assert g["eig_real"][0, 0, 0] != 123.0
        np.testing.assert_allclose(g["gamma_pe"][...], f["pe_gamma"][...])


def test_user_errors_are_one_line(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "missing.h5")]) == 2
    bad = tmp_path / "other.h5"
    with h5py.File(bad, "w") as f:
        f["x"] = [1.0]
    assert main(["analyze", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("hafc analyze: error:") for line in err)
