"""Config loading, overrides, errors, and the ``hafc simulate`` command."""

import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.cli.main import main
from hafc_jax.closed_loop import (
    BuildError,
    ConfigError,
    build,
    default_params,
    load_config,
    make_config,
    parse_overrides,
    simulate,
    stack_params,
)

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_configs_load_with_overrides():
    cfg = load_config(ROOT / "configs/linear_damaged_wing.toml", {"dt": 0.005, "gamma": "1e2"})
    assert cfg.plant == "linear" and cfg.dt == 0.005 and cfg.gamma == (100.0, 100.0, 100.0)
    assert cfg.damage_case == 4 and cfg.direct
    g = load_config(ROOT / "configs/gtm_damaged_wing.toml")
    assert g.plant == "gtm" and g.basis == "gtm"
    hash(cfg)  # static under jit: hashable, frozen
    with pytest.raises(ValueError):
        cfg.dt = 1.0
    assert parse_overrides(["kp=[1, 2, 3]", "indirect=rls"]) == {"kp": [1, 2, 3], "indirect": "rls"}


@pytest.mark.parametrize(
    "over,msg",
    [({"gama": 1.0}, "unknown config key 'gama'"), ({"dt": -1.0}, "bad value for 'dt'"),
     ({"indirect": "kalman"}, "bad value for 'indirect'")],
)  # fmt: skip
def test_config_errors_are_one_line(over, msg):
    with pytest.raises(ConfigError) as e:
        load_config(ROOT / "configs/linear_damaged_wing.toml", over)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_cli_simulate_json_and_user_error(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        'plant = "linear"\nlinear_model = "nasa_synthetic"\nduration_s = 2.0\ndirect = true\n'
    )
    assert main(["simulate", str(cfg), "--set", "gamma=100", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["ise"]) == 3 and out["status"] == 0 and out["max_abs_error"][1] > 0
    assert main(["simulate", str(cfg), "--set", "nope=1"]) == 2
    err = capsys.readouterr().err
    assert "unknown config key 'nope'" in err and err.count("\n") == 1
    assert main(["simulate", str(tmp_path / "missing.toml")]) == 2


@pytest.mark.parametrize(
    "over,msg",
    [({"damage_case": 7}, "damage cases are 0 (undamaged) to 6"),
     ({"damage_case": -1}, "damage cases are 0 (undamaged) to 6"),
     ({"duration_s": 0.004}, "shorter than one step"),
     ({"pe_window_s": [5.0, 2.0]}, "pe_window_s"), ({"pe_window_s": [3.0, 3.0]}, "pe_window_s"),
     ({"pe_window_s": [25.0, 30.0]}, "pe_window_s"), ({"pe_window_s": [-1.0, 3.0]}, "pe_window_s"),
     ({"eas_kt": -5.0}, "bad value for 'eas_kt'"), ({"eas_kt": 0.0}, "bad value for 'eas_kt'"),
     ({"altitude_ft": -10.0}, "troposphere"), ({"altitude_ft": 40000.0}, "troposphere"),
     ({"dt": 0.0}, "bad value for 'dt'"), ({"kp": [3.0, 0.0, 3.0]}, "bad value for 'kp'"),
     ({"ki": [3.0, 3.0, -1.0]}, "bad value for 'ki'"), ({"ref_a": [2.0, 0.0, 2.0]}, "'ref_a'"),
     ({"delay_s": 0.3}, "exceeds delay_max_s"), ({"delay_s": -0.01}, "bad value for 'delay_s'")],
)  # fmt: skip
def test_out_of_range_configs_are_refused_in_one_line(over, msg):
    with pytest.raises(ConfigError) as e:
        load_config(ROOT / "configs/linear_damaged_wing.toml", over)
    text = str(e.value)
    assert msg in text and "\n" not in text
    assert "{" not in text  # a model-level error does not print the whole config dict


def test_eq9_is_reported_not_enforced():
    assert load_config(ROOT / "configs/gtm_damaged_wing.toml").meets_eq9  # Ki = Kp^2 / 4
    assert not make_config({"kp": (2.0, 3.0, 4.0), "ki": (2.5, 3.0, 1.5)}).meets_eq9


def test_explicit_learning_params_out_of_range_are_refused():
    cfg = make_config({"linear_model": "nasa_synthetic"})
    with pytest.raises(ConfigError, match="damage cases"):
        default_params(cfg, damage_case=7)  # a JAX gather would clamp it to case 6
    with pytest.raises(ConfigError, match="delay_max_s"):
        default_params(cfg, delay_s=0.25)  # the ring buffer would hold its oldest value
    with pytest.raises(ConfigError, match="delay_s must be >= 0"):
        default_params(cfg, delay_s=-0.1)
    ok = default_params(cfg)
    with pytest.raises(ConfigError, match=r"got \[9\]"):
        stack_params([ok, ok._replace(damage_case=jnp.asarray(9, jnp.int32))])
    with pytest.raises(ConfigError, match="delay_max_s"):
        stack_params([ok, ok._replace(delay_s=jnp.asarray(0.5))], cfg)
    assert stack_params([ok, ok], cfg).damage_case.shape == (2,)


def test_duration_not_a_whole_number_of_blocks_runs_every_step():
    # 27 steps, save_every 10: every step runs (before, 20 did) and the history samples
    # t = 0, 0.1, 0.2. Limits below the trim elevator: every step counts as saturated, so the
    # saturated time is the number of steps run times dt.
    cfg = make_config(
        dict(linear_model="nasa_synthetic", duration_s=0.27, save_every=10,
             position_limit=(1e-4, 1e-4, 1e-4))
    )  # fmt: skip
    assert cfg.n_steps == 27 and cfg.n_saved == 3
    tr = simulate(cfg, default_params(cfg))
    np.testing.assert_allclose(np.asarray(tr.history.t), [0.0, 0.1, 0.2], atol=1e-15)
    assert abs(float(tr.metrics.saturated_time_s) - 0.27) < 1e-12


def test_cli_simulate_trim_failure_is_a_user_error(tmp_path, capsys):
    # 20 kt EAS: the GTM does not trim (the trim's compile is shared with every GTM test)
    cfg = tmp_path / "c.toml"
    cfg.write_text('plant = "linear"\nlinear_model = "gtm"\neas_kt = 20.0\nduration_s = 1.0\n')
    assert main(["simulate", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "GTM trim did not converge at 20.0 kt EAS" in err and err.count("\n") == 1
    assert main(["simulate", str(cfg), "--set", "eas_kt=-5"]) == 2  # refused before any trim
    assert "bad value for 'eas_kt'" in capsys.readouterr().err
    with pytest.raises(BuildError) as e:  # the sweep catches it as a ValueError
        build(load_config(cfg))
    assert isinstance(e.value, ConfigError) and isinstance(e.value, ValueError)
