"""Issue 11 item 3: `hafc compare A.h5 B.h5`: the table's differences against the files' own
numbers, the difference heatmap's cells, and the one-line refusal of different grids."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from workflow_common import TINY_LINEAR_CONFIG

from hafc_jax.cli.main import main

pytest.importorskip("hafc_jax.closed_loop")

CONFIG = TINY_LINEAR_CONFIG


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("wfcompare")
    (d / "lin.toml").write_text(CONFIG)
    out = {}
    for name, grid, sets in (
        ("a", "gamma = [0.0, 100.0, 1000.0]\nmu = [0.0, 0.5]", []),
        ("b", "gamma = [0.0, 100.0, 1000.0]\nmu = [0.0, 0.5]", ["--set", "kp=[4.0, 4.0, 4.0]"]),
        ("c", "gamma = [0.0, 100.0, 3000.0]\nmu = [0.0, 0.5]", []),
    ):
        spec = d / f"{name}.toml"
        spec.write_text(f'name = "{name}"\nbase = "lin.toml"\n[output]\nhistories = false\n'
                        f"[grid]\n{grid}\n")  # fmt: skip
        out[name] = d / f"{name}.h5"
        assert main(["sweep", str(spec), "-o", str(out[name]), "--no-progress", *sets]) == 0
    return d, out


def test_table_and_heatmap_of_the_difference(files, capsys):
    from hafc_jax.cli._compare import difference_table
    from hafc_jax.io import Results

    d, f = files
    png = d / "diff.png"
    assert main(["compare", str(f["a"]), str(f["b"]), "-o", str(png)]) == 0
    text = capsys.readouterr().out
    assert png.is_file() and "6 combinations done in both" in text and "ise:q" in text
    # issue 22: the table gave no units
    (ise_row,) = [ln for ln in text.splitlines() if ln.startswith("ise:q ")]
    assert ise_row.endswith("  [(rad/s)^2 s]") and "gamma=" in ise_row
    assert "[units of A, B, B-A]" in text.splitlines()[2]
    with h5py.File(f["a"], "r") as ha, h5py.File(f["b"], "r") as hb:
        ia, ib = ha["ise"][:, 1], hb["ise"][:, 1]
        hfa, hfb = ha["hf_fraction"][...], hb["hf_fraction"][...]
    assert not np.allclose(ia, ib)  # the gains differ: something to compare
    with Results(f["a"]) as ra, Results(f["b"]) as rb:
        rows, counts = difference_table(ra, rb)
        by = {r["metric"]: r for r in rows}
        np.testing.assert_allclose(by["ise:q"]["max_abs_diff"], np.max(np.abs(ib - ia)))
        np.testing.assert_allclose(by["ise:q"]["mean_b"], np.mean(ib))
        np.testing.assert_allclose(by["hf_fraction"]["max_abs_diff"], np.max(np.abs(hfb - hfa)))
        assert by["ise:q"]["at_abs"] == int(np.argmax(np.abs(ib - ia)))
        # issue 22: 'at' was the largest absolute difference's, beside the largest relative one
        rel = np.abs(ib - ia) / np.maximum(np.abs(ia), np.abs(ib))
        assert by["ise:q"]["at_rel"] == int(np.argmax(rel))
        np.testing.assert_allclose(by["ise:q"]["max_rel_diff"], rel.max(), rtol=1e-15)
        assert counts == {"both_done": 6, "both_ok": 6, "status_differs": 0}
        from hafc_jax.cli._compare import difference_figure

        fig = difference_figure(ra, rb, metric="ise:q", x="gamma", y="mu")
        cells = fig.axes[0].images[0].get_array()
        gam, mu = ra.param("gamma"), ra.param("mu")
        for c in range(6):
            i, j = list(np.unique(mu)).index(mu[c]), list(np.unique(gam)).index(gam[c])
            np.testing.assert_allclose(cells[i, j], ib[c] - ia[c], rtol=1e-12)


def test_relative_differences_never_overflow_and_the_map_diverges_at_zero(files, capsys):
    # issue 22: a RuntimeWarning (overflow in divide) and inf leaked out; B - A used viridis
    import warnings

    from hafc_jax.cli._compare import difference_figure, relative_difference
    from hafc_jax.io import Results

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = relative_difference([0.0, 1.0, 0.0, -2.0, 1e-300], [1e-3, 2.0, 0.0, 2.0, 0.0])
        np.testing.assert_array_equal(r, [1.0, 0.5, 0.0, 2.0, -1.0])
        _, f = files
        assert main(["compare", str(f["a"]), str(f["b"]), "--no-figure"]) == 0
        out = capsys.readouterr().out
        assert "inf" not in out and "gamma=" in out and "mu=" in out
        with Results(f["a"]) as ra, Results(f["b"]) as rb:
            fig = difference_figure(ra, rb, metric="ise:q", x="gamma", y="mu")
            im = fig.axes[0].images[0]
            assert im.get_cmap().name.startswith("RdBu_r")
            assert im.norm.vmin == -im.norm.vmax  # centred on zero
            fig = difference_figure(ra, rb, metric="weight_norm_peak", x="gamma", y="mu",
                                    relative=True)  # fmt: skip
            assert np.isfinite(fig.axes[0].images[0].get_array()).all()


def test_a_file_against_itself_differs_by_zero(files, capsys):
    _, f = files
    assert main(["compare", str(f["a"]), str(f["a"]), "--no-figure"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("ise:q"))
    assert float(line.split()[3]) == 0.0


def test_different_grids_are_refused_in_one_line(files, capsys):
    _, f = files
    assert main(["compare", str(f["a"]), str(f["c"])]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "the grids differ: axis gamma value 2 is 1000" in err and "3000" in err
