"""Issue 11 item 6: the studies behind commands; every claim verdict carries the run length and
grid it came from, and runs too short to decide give "not checked at this length"."""

from __future__ import annotations

import json

import pytest
from workflow_common import TINY_LINEAR_CONFIG

from hafc_jax.cli.main import main

pytest.importorskip("hafc_jax.closed_loop")

CONFIG = TINY_LINEAR_CONFIG


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("wfstudy")
    (d / "lin.toml").write_text(CONFIG)
    spec = d / "fig04.toml"
    spec.write_text('name = "fig04"\nbase = "lin.toml"\n[output]\nhistories = false\n'
                    "[grid]\ngamma = [0.0, 10.0, 100.0, 1000.0]\nmu = 0.0\n")  # fmt: skip
    res = d / "res"
    res.mkdir()
    out = res / "fig04_direct_gamma.h5"
    assert main(["sweep", str(spec), "-o", str(out), "--no-progress"]) == 0
    return res


def test_short_runs_are_not_checked_and_say_their_length(results_dir, capsys, tmp_path):
    assert main(["study", "claims", "--results-dir", str(results_dir), "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "C1: not checked at this length  [fig04_direct_gamma.h5: 1 s, dt 0.01 s, 4 comb" in text
    assert "C2: not checked at this length" in text
    assert "C3: not evaluated" in text  # no fig06 file
    table = {c["id"]: c for c in json.loads((tmp_path / "claims.json").read_text())}
    c1 = table["C1"]
    assert c1["holds"] is None and c1["too_short"] is True
    assert c1["runs"][0]["duration_s"] == 1.0
    assert c1["runs"][0]["grid"] == {"gamma": [0.0, 10.0, 100.0, 1000.0], "mu": [0.0]}
    assert "their reading, not a verdict" in c1["evidence"]
    md = (tmp_path / "claims.md").read_text()
    assert "| C1 |" in md and "not checked at this length" in md and "1 s, dt 0.01 s" in md


def test_a_length_that_suffices_gives_a_verdict_with_its_run(results_dir, capsys):
    from hafc_jax.sweep import claims

    table = claims.evaluate(results_dir, min_duration_s=1.0)
    c1 = table[0]
    assert c1.verdict in ("holds", "does not hold") and not c1.too_short
    assert c1.runs[0]["duration_s"] == 1.0
    # the same verdict as the claim's own check on the file
    from hafc_jax.io import Results

    with Results(results_dir / "fig04_direct_gamma.h5") as res:
        assert claims.c1(res).holds is c1.holds
    assert main(["study", "claims", "--results-dir", str(results_dir),
                 "--min-duration", "1"]) == 0  # fmt: skip
    assert f"C1: {c1.verdict}" in capsys.readouterr().out


def test_prediction_records_its_run_and_the_command_checks_its_folder(tmp_path, capsys):
    from hafc_jax.studies.prediction import run_record, study_config

    rec = run_record(study_config(), {"gamma_delay": [1e2, 1e3]}, 7)
    assert rec["duration_s"] == 10.0 and rec["dt"] == 0.002 and rec["plant"] == "linear"
    assert rec["grid"] == {"gamma_delay": [100.0, 1000.0]} and rec["bisection_iterations"] == 7
    code = main(["study", "prediction", "--out", str(tmp_path / "no" / "such")])
    assert code == 2 and "does not exist" in capsys.readouterr().err
    assert main(["study"]) == 2


def test_the_prediction_study_writes_to_out_and_names_its_gains_as_the_readme(
    monkeypatch, tmp_path, capsys
):
    # issue 22: --out defaulted to docs/figures (the committed figures), and `--gains study`
    # meant Kp = Ki = 3 where the README calls Kp = 12, Ki = 36 the study's gains
    from hafc_jax.cli.main import build_parser
    from hafc_jax.studies import prediction

    args = build_parser().parse_args(["study", "prediction"])
    assert args.out == "out/study" and args.gains == "soft"
    seen = []

    def fake_study(fg, dg, it, **over):
        seen.append(over)
        raise SystemExit(0)  # stop before writing anything

    monkeypatch.setattr(prediction, "run_study", fake_study)
    for gains, kp in (("soft", None), ("study", (12.0, 12.0, 12.0)), ("gtm", (12.0, 12.0, 12.0))):
        with pytest.raises(SystemExit):
            prediction.main(["--quick", "--gains", gains, "--out", str(tmp_path)])
        assert seen[-1].get("kp") == kp


def test_the_tuning_study_refuses_bad_choices_in_one_line(capsys):
    # issue 17 item 8: the tuner-vs-grid study is `hafc study tuning` (hafc_jax/studies/tuning.py)
    for argv, words in (
        (["--cases", "direct,foo"], "--cases: unknown 'foo' (known: direct, hybrid)"),
        (["--methods", ""], "--methods: name at least one"),
        (["--grids", "32,x"], "--grids: comma-separated integers"),
        (["--grids", "1"], "--grids: each size must be >= 2"),
    ):
        assert main(["study", "tuning", *argv]) == 2
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, err
