"""Grid values the base config cannot honour are refused with one line (exit 2 on the CLI),
before anything is traced or simulated: delays beyond the delay buffer, damage cases that do
not exist or that the plant would not simulate as asked, and a plant whose trim fails."""

from __future__ import annotations

from pathlib import Path

import pytest

from hafc_jax.cli.main import main
from hafc_jax.sweep import SpecError, loads_spec
from hafc_jax.sweep.spec import check_against_config

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
GTM = ROOT / "configs" / "gtm_damaged_wing.toml"


def _spec(grid: str, base: Path = LINEAR):
    return loads_spec(f'name = "v"\nbase = "{base}"\n[grid]\n{grid}\n', where="v.toml")


def _config(base: Path, **overrides):
    from hafc_jax.closed_loop import load_config

    return load_config(base, overrides=overrides)


def _one_line_exit_2(capsys, argv, needle):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "\n" not in err, err
    assert needle in err, err
    return err


@pytest.mark.parametrize("bad", ["-1", "7", "[0, 4, 9]"])
def test_damage_case_outside_0_to_6_is_a_spec_error(bad):
    with pytest.raises(SpecError, match=r"v\.toml: grid\.damage_case: damage cases are 0"):
        _spec(f"damage_case = {bad}")


def test_damage_cases_0_to_6_parse():
    assert _spec("damage_case = [0, 1, 2, 3, 4, 5, 6]").axis("damage_case").values == tuple(
        float(k) for k in range(7)
    )


def test_delay_above_the_buffer_is_refused_with_axis_value_and_limit():
    config = _config(LINEAR, delay_max_s=0.2)
    check_against_config(_spec("delay_s = [0.0, 0.2]"), config)  # the limit itself is fine
    with pytest.raises(SpecError) as info:
        check_against_config(_spec("delay_s = [0.0, 0.5]"), config)
    msg = str(info.value)
    assert "grid.delay_s" in msg and "0.5" in msg and "delay_max_s = 0.2" in msg
    assert "\n" not in msg
    # raising the limit in the overrides makes the same grid acceptable
    check_against_config(_spec("delay_s = [0.0, 0.5]"), _config(LINEAR, delay_max_s=0.5))


def test_damage_case_grids_are_accepted_on_both_plants():
    # Issue 7: each run is trimmed (and, on the linear plant, linearised) at its own damage
    # case, so a damage-case axis is a sweep like any other (it used to be refused for cases
    # other than the config's; tests/test_closed_loop_structure.py checks the runs themselves)
    check_against_config(_spec("damage_case = [0, 1, 4]"), _config(LINEAR))
    check_against_config(_spec("damage_case = [0, 1, 5]", GTM), _config(GTM, damage_onset_s=0.0))
    check_against_config(_spec("damage_case = [0, 1, 5]", GTM), _config(GTM, damage_onset_s=2.0))
    with pytest.raises(SpecError, match="damage cases are 0"):
        check_against_config(_spec("damage_case = [0, 7]", GTM), _config(GTM))


def test_cli_refuses_a_clipped_delay_before_simulating(tmp_path, capsys):
    spec = tmp_path / "d.toml"
    spec.write_text(f'name = "d"\nbase = "{LINEAR}"\n[grid]\ndelay_s = [0.0, 0.5]\n')
    out = tmp_path / "d.h5"
    _one_line_exit_2(
        capsys, ["sweep", str(spec), "-o", str(out), "--no-progress"], "exceeds the base config"
    )
    assert not out.exists()


def test_cli_turns_a_trim_failure_into_a_one_line_error(tmp_path, capsys):
    # 20 kt EAS is far below what the GTM can trim at (the config accepts any eas_kt > 0)
    spec = tmp_path / "t.toml"
    spec.write_text(f'name = "t"\nbase = "{LINEAR}"\n[grid]\ngamma = [0.0]\n')
    out = tmp_path / "t.h5"
    argv = ["sweep", str(spec), "-o", str(out), "--set", "eas_kt=20", "--no-progress"]
    err = _one_line_exit_2(capsys, argv, "cannot build the plant")
    assert "trim did not converge" in err
    assert not out.exists()
