"""Issue 7 through the sweep: every run parameter is a grid axis; `kp = [...]` sets the three
axes together; a damage-case axis runs each combination in its own trim. End to end with the
real closed loop (`hafc sweep`, the linear GTM plant, a short horizon)."""

from __future__ import annotations

from pathlib import Path

import h5py
import jax
import numpy as np
import pytest

from hafc_jax.cli.main import main
from hafc_jax.closed_loop import default_params, load_config, simulate
from hafc_jax.sweep import SpecError, loads_spec
from hafc_jax.sweep.grid import expand
from hafc_jax.sweep.rows import batched_params

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
OVERRIDES = {"duration_s": 0.6, "doublet_start_s": 0.1, "doublet_half_period_s": 0.2}


def _spec(grid: str) -> str:
    over = "\n".join(f"{k} = {v}" for k, v in OVERRIDES.items())
    return f'name = "p"\nbase = "{LINEAR}"\n[overrides]\n{over}\n[grid]\n{grid}\n'


def test_a_group_axis_is_one_axis_that_sets_its_three_members():
    spec = loads_spec(_spec("kp = [8.0, 12.0]\ngamma = [0.0, 100.0]"))
    assert spec.axis_names == ("kp", "gamma")
    grid = expand(spec)
    assert grid.shape == (2, 2)
    np.testing.assert_array_equal(grid.values_at(np.arange(4))["kp"], [8.0, 8.0, 12.0, 12.0])
    cfg = load_config(LINEAR, OVERRIDES)
    run = batched_params(grid, default_params(cfg), np.arange(4))
    for stem, want in (("kp", [8.0, 8.0, 12.0, 12.0]), ("gamma", [0.0, 100.0, 0.0, 100.0])):
        for axis in "pqr":
            np.testing.assert_array_equal(getattr(run, f"{stem}_{axis}"), want)


@pytest.mark.parametrize(
    ("grid", "says"),
    [
        ("kp = [8.0, -1.0]", "must be > 0"),
        ("kp = [8.0]\nkp_q = [9.0]", "both set kp_q"),
        ("kq = [8.0]", "unknown grid axis 'kq'"),
        ("altitude_ft = [40000.0]", "troposphere"),
        ("damage_case = [0, 7]", "damage cases are 0"),
    ],
)
def test_run_parameter_axes_follow_their_rules(grid, says):
    with pytest.raises(SpecError, match=says):
        loads_spec(_spec(grid))


def test_sweep_over_kp_and_damage_case_each_run_in_its_own_trim(tmp_path):
    spec = tmp_path / "p.toml"
    spec.write_text(_spec("kp = [8.0, 12.0]\ndamage_case = [0, 4]\ngamma = 100.0"))
    out = tmp_path / "p.h5"
    assert main(["sweep", str(spec), "-o", str(out), "--no-progress"]) == 0
    with h5py.File(out, "r") as f:
        assert f["done"][...].all() and np.all(f["status"][...] == 0)
        kp = f["param_kp_q"][...]
        case = f["param_damage_case"][...]
        ise = f["ise"][...]
    np.testing.assert_array_equal(kp, [8.0, 8.0, 12.0, 12.0])
    np.testing.assert_array_equal(case, [0, 4, 0, 4])
    cfg = load_config(LINEAR, OVERRIDES)
    for i in range(4):  # each row is the single run with that gain and that case's own trim
        single = simulate(cfg, default_params(cfg, gamma=100.0, kp=kp[i], damage_case=case[i]))
        ref = np.asarray(jax.device_get(single.metrics.ise))
        np.testing.assert_allclose(ise[i], ref, rtol=1e-10, atol=0)
    assert len({round(float(v), 15) for v in ise[:, 1]}) == 4
