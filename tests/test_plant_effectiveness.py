"""The loss-of-effectiveness plant (hafc_jax/plant/effectiveness.py), added by the "How to add a
plant" recipe of docs/design.md: its numbers against the linear GTM plant's and the closed form
B diag(lambda), its indirect truth [0, 0, B_w (diag(lambda) - I)], and runs of it: with full
effectiveness and ideal actuators the inversion is exact (the rates follow the reference model),
and with half of every surface the direct law takes back part of the lost tracking."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hafc_jax
from hafc_jax.closed_loop import condition_numbers, default_params, load_config, simulate_batch
from hafc_jax.closed_loop._numbers import plant_and_model, plant_of
from hafc_jax.closed_loop._structure import structure
from hafc_jax.plant import PLANTS, EffectivenessPlant
from hafc_jax.plant.effectiveness import EFFECTIVENESS
from hafc_jax.plant.numbers import rate_form

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"


def _config(**over):
    hafc_jax.enable_x64()
    return load_config(LINEAR, {"plant": "effectiveness", **over}, parse_strings=False)


def test_it_is_a_plant_of_the_registry_and_the_config():
    assert PLANTS["effectiveness"] is EffectivenessPlant
    cfg = _config()
    assert isinstance(plant_of(structure(cfg)), EffectivenessPlant)
    assert cfg.basis == "reduced"  # its trait, the linear plant's


@pytest.mark.parametrize("case", sorted(EFFECTIVENESS))
def test_its_numbers_are_the_undamaged_linear_gtm_with_weakened_surfaces(case):
    cfg = _config()
    lin = structure(load_config(LINEAR, {"plant": "linear", "linear_model": "gtm"},
                                parse_strings=False))  # fmt: skip
    e, a = cfg.eas_kt, cfg.altitude_ft
    mine = condition_numbers(structure(cfg), e, a, case)
    ref = condition_numbers(lin, e, a, 0)
    lam = np.asarray(EFFECTIVENESS[case])
    np.testing.assert_array_equal(mine.A_nominal, ref.A_nominal)
    np.testing.assert_array_equal(mine.B_nominal, ref.B_nominal)
    np.testing.assert_array_equal(mine.A_damaged, ref.A_nominal)  # the aerodynamics unchanged
    np.testing.assert_array_equal(mine.B_damaged, ref.B_nominal * lam)  # B diag(lambda)
    np.testing.assert_array_equal(mine.damaged.surfaces, ref.nominal.surfaces)
    assert bool(np.all(mine.converged))


def test_its_indirect_truth_is_the_lost_effectiveness():
    cfg = _config()
    s = structure(cfg)
    cn = condition_numbers(s, cfg.eas_kt, cfg.altitude_ft, 4)
    cn1 = jax.tree_util.tree_map(lambda x: np.asarray(x)[0], cn)  # the one row
    pp, model = plant_and_model(s, cn1, jnp.asarray(4), jnp.asarray(0.0), None)
    truth, valid = plant_of(s).indirect_truth(pp, model, jnp.asarray(1.0))
    _, _, Bw = rate_form(cn1.A_nominal, cn1.B_nominal)
    want = np.concatenate([np.zeros((3, 6)), np.asarray(Bw) * (np.asarray(EFFECTIVENESS[4]) - 1)],
                          axis=1)  # fmt: skip
    assert bool(valid)
    np.testing.assert_allclose(truth, want, rtol=0, atol=1e-15 * np.abs(want).max())


def test_full_effectiveness_tracks_exactly_and_the_direct_law_recovers_half_of_it():
    cfg = _config(duration_s=6.0, actuator="ideal", direct=True)
    base = default_params(cfg)
    n = 3
    p = base._replace(**{f: np.full(n, getattr(base, f)) for f in base._fields})
    p = p._replace(
        damage_case=np.array([0, 4, 4], np.int32), gamma_q=np.array([0.0, 0.0, 1000.0]),
        gamma_p=np.zeros(n), gamma_r=np.zeros(n),
    )  # fmt: skip
    m = simulate_batch(cfg, p).metrics
    ise = np.asarray(m.ise)[:, 1]
    assert list(np.asarray(m.status)) == [0, 0, 0]
    # exact inversion (undamaged, ideal surfaces): only the Tikhonov floor's residue is left
    assert ise[0] < 1e-9 * ise[1]
    # half of every surface: the direct law's adaptation takes back tracking
    assert ise[2] < 0.5 * ise[1]
