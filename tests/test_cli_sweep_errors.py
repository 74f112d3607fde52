"""`hafc sweep/inspect/plot/paper`: bad inputs give one-line errors and exit 2; inspect and plot
work on a file made with the TEST-ONLY FAKE simulate (tests/test_sweep_fake.py)."""

from __future__ import annotations

import pytest
from test_sweep_fake import run_fake_sweep

from hafc_jax.cli.main import main

SPEC = """
name = "cli"
base = "unused.toml"
[grid]
gamma = {logspace = [1, 3, 3], prepend = [0.0]}
mu = [0.0, 1.0]
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "r.h5"
    run_fake_sweep(path, SPEC, batch_size=3)
    return path


def one_line_error(capsys, argv, needle):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "\n" not in err, err
    assert needle in err, err
    return err


def test_sweep_bad_inputs(tmp_path, capsys, results):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\nbase = "configs/x.toml"\n[grid]\ngama = [1.0]\n')
    one_line_error(capsys, ["sweep", str(bad)], "unknown grid axis 'gama'")
    one_line_error(capsys, ["sweep", str(tmp_path / "none.toml")], "not found")
    one_line_error(capsys, ["sweep", "--batch-size", "0"], "--batch-size must be a positive")
    one_line_error(capsys, ["sweep", "--batch-size", "x"], "--batch-size must be a positive")
    one_line_error(capsys, ["sweep", "--resume", "--overwrite"], "exclude each other")
    one_line_error(capsys, ["sweep", "--set", "novalue"], "--set expects KEY=VALUE")
    one_line_error(capsys, ["sweep", str(bad).replace("bad", "x"), "-o", str(results)], "not found")
    ok = tmp_path / "ok.toml"
    ok.write_text('name = "o"\nbase = "configs/x.toml"\n[grid]\ngamma = [1.0]\n')
    one_line_error(capsys, ["sweep", str(ok), "-o", str(results)], "exists; pass --resume")
    missing_base = tmp_path / "mb.toml"
    missing_base.write_text('name = "o"\nbase = "nowhere/x.toml"\n[grid]\ngamma = [1.0]\n')
    one_line_error(
        capsys,
        ["sweep", str(missing_base), "-o", str(tmp_path / "o.h5")],
        "base config 'nowhere/x.toml' not found",
    )


def test_inspect(capsys, results, tmp_path):
    assert main(["inspect", str(results)]) == 0
    out = capsys.readouterr().out
    assert "grid: 4 x 2 = 8 combinations" in out
    assert "done: 8/8 (100.0%)" in out
    assert "status: ok 8" in out
    assert "best by pitch-rate ISE" in out and "worst by pitch-rate ISE" in out
    one_line_error(capsys, ["inspect", str(tmp_path / "missing.h5")], "not found")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    one_line_error(capsys, ["inspect", str(junk)], "cannot read")


@pytest.mark.parametrize(
    "argv",
    [
        ["--kind", "time"],
        ["--kind", "time", "--select", "mu=0", "--component", "p"],
        ["--kind", "weights", "--select", "gamma=10;gamma=1000"],
        ["--kind", "metric", "--metric", "ise:q"],
        ["--kind", "metric", "--metric", "hf_fraction", "--x", "mu"],
        ["--kind", "heatmap", "--metric", "ise:q", "--x", "gamma", "--y", "mu"],
    ],
)
def test_plot_kinds_write_pngs(tmp_path, capsys, results, argv):
    out = tmp_path / "f.png"
    assert main(["plot", str(results), *argv, "-o", str(out)]) == 0
    assert out.stat().st_size > 5000
    assert out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--kind", "pie"], "--kind must be one of"),
        (["--select", "nu=1"], "'nu' is not a grid axis"),
        (["--select", "gamma"], "--select expects axis=value"),
        (["--select", "gamma=abc"], "is not a number"),
        (
            ["--select", "gamma=5"],
            "no finished combination has gamma = 5; gamma = 0, 10, 100, 1000",
        ),
        (["--kind", "metric", "--metric", "ise"], "has components; write ise:"),
        (["--kind", "metric", "--metric", "nope"], "no metric 'nope'"),
        (["--kind", "time", "--component", "z"], "has components p, q, r"),
        (["--kind", "heatmap", "--x", "gamma", "--y", "nu"], "'nu' is not a grid axis"),
        (["--kind", "weights", "--weights", "both"], "--weights must be"),
        (["--kind", "rootlocus"], "no bounded linear analysis for"),
    ],
)
def test_plot_bad_inputs(tmp_path, capsys, results, argv, needle):
    one_line_error(capsys, ["plot", str(results), *argv, "-o", str(tmp_path / "x.png")], needle)


def test_plot_heatmap_needs_two_different_axes(tmp_path, capsys, results):
    argv = ["plot", str(results), "--kind", "heatmap", "--x", "gamma", "--y", "gamma"]
    one_line_error(capsys, [*argv, "-o", str(tmp_path / "h.png")], "two different grid axes")
    assert not (tmp_path / "h.png").exists()


@pytest.mark.parametrize(
    ("name", "needle"),
    [("x.pdfq", "unknown figure format 'pdfq'"), ("x", "no file extension")],
)
def test_plot_unknown_format_fails_before_reading_the_file(tmp_path, capsys, name, needle):
    # the results file does not exist: the format is refused before it is looked at
    argv = ["plot", str(tmp_path / "missing.h5"), "-o", str(tmp_path / name)]
    one_line_error(capsys, argv, needle)


def test_plot_other_formats_by_extension(tmp_path, capsys, results):
    out = tmp_path / "f.svg"
    assert main(["plot", str(results), "-o", str(out)]) == 0
    assert out.read_text()[:200].lstrip().startswith("<?xml")


def test_plot_creates_only_the_last_directory(tmp_path, capsys, results):
    deep = tmp_path / "typo" / "figs" / "f.png"
    one_line_error(capsys, ["plot", str(results), "-o", str(deep)], "does not exist")
    assert not (tmp_path / "typo").exists()
    one_level = tmp_path / "figs" / "f.png"
    assert main(["plot", str(results), "-o", str(one_level)]) == 0
    assert one_level.read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "file").write_text("")
    one_line_error(capsys, ["plot", str(results), "-o", str(tmp_path / "file" / "f.png")], "not a")


def test_paper_bad_inputs(tmp_path, capsys):
    one_line_error(capsys, ["paper", "--sweeps", str(tmp_path / "none")], "not found")
    one_line_error(capsys, ["paper", "--only", "zzz"], "no sweep spec selected")
    deep = tmp_path / "typo" / "figures"
    argv = ["paper", "--out", str(deep), "--results-dir", str(tmp_path / "res"), "--only", "fig04"]
    one_line_error(capsys, argv, "--out: directory")
    assert not (tmp_path / "res").exists()  # refused before any sweep ran
    assert not (tmp_path / "typo").exists()


def test_inspect_partial_file(tmp_path, capsys):
    from test_sweep_fake import Interrupt, failing_simulate

    path = tmp_path / "p.h5"
    with pytest.raises(Interrupt):
        run_fake_sweep(path, SPEC, sim=failing_simulate(100.0), batch_size=2)
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "done: 4/8 (50.0%)" in out and "not run 4" in out and "ok 4" in out
