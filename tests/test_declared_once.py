"""Each number declared once (issue 17 item 5): a run parameter's or config vector's declaration in
hafc_jax/parameters.py (``RUN_FIELDS``, ``VECTORS``) is its config key with its default, its leaf
of ``closed_loop.Params`` and its row of docs/config.md; nothing else states them."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np

from hafc_jax import parameters as names
from hafc_jax.closed_loop import Params, RunParams, SimConfig
from hafc_jax.closed_loop._params import VectorLeaves, to_params, vector_leaves
from hafc_jax.docs_config import rows

ROOT = Path(__file__).resolve().parents[1] / "hafc_jax"


DEG = math.pi / 180.0
# The defaults as the hand-written SimConfig stated them before item 5 (docs/config.md at
# b41886d): an independent record, so a typo in a declaration's default fails here
DOCUMENTED = {
    "eas_kt": 90.0, "altitude_ft": 300.0, "damage_case": 4, "damage_onset_s": 0.0,
    "direct_basis_gain": 0.3, "kp": (3.0, 3.0, 3.0), "ki": (3.0, 3.0, 3.0),
    "ref_a": (2.0, 2.0, 2.0), "inversion_floor": 1e-5, "doublet_start_s": 1.0,
    "doublet_half_period_s": 2.0, "doublet_amplitude": 0.05,
    "multisine_amplitude": (0.05, 0.05, 0.05), "multisine_freqs_hz": (0.1, 0.23, 0.41, 0.67),
    "multisine_start_s": 0.5, "actuator_tau_s": 0.025,
    "position_limit": (20 * DEG, 30 * DEG, 30 * DEG), "rate_limit": (150 * DEG,) * 3,
    "accel_filter_tau_s": 0.02, "bound_rate": 5.0, "bound_angle": 0.7,
    "bound_speed_fraction": 0.5, "bound_weight": 1e6, "hf_cutoff_factor": 5.0,
    "pe_window_s": (0.0, math.inf), "gamma": (0.0, 0.0, 0.0), "mu": (0.0, 0.0, 0.0),
    "lam": (0.0, 0.0, 0.0), "eta": (0.0, 0.0, 0.0), "r": 0.0, "sigma": 0.0, "nu": 0.0,
    "delay_s": 0.0, "gyro_noise_std": 0.0, "turbulence_w20_kt": 0.0, "seed": 0,
    "deadzone": 0.0,  # added with the dead-zone law (2026-12-25): 0, the direct law at mu = 0
}  # fmt: skip


def test_the_declared_defaults_are_the_documented_ones():
    declared = {names.GROUP_OF.get(f.name, f.name) for f in names.RUN_FIELDS} | {
        v.name for v in names.VECTORS
    }
    assert declared == set(DOCUMENTED)  # a new key needs its row here
    cfg = SimConfig()
    for key, value in DOCUMENTED.items():
        assert getattr(cfg, key) == value, key


def test_the_config_keys_and_defaults_are_the_declarations():
    cfg = SimConfig()
    for f in names.RUN_FIELDS:
        assert cfg.run_value(f.name) == f.default, f.name
        assert isinstance(cfg.run_value(f.name), int if f.integer else float), f.name
    for v in names.VECTORS:
        assert getattr(cfg, v.name) == tuple(v.default), v.name
    declared = {names.GROUP_OF.get(f.name, f.name) for f in names.RUN_FIELDS} | {
        v.name for v in names.VECTORS
    }
    assert declared <= set(SimConfig.model_fields)


def test_simconfig_and_the_params_module_write_no_declared_key_by_hand():
    # the class body of SimConfig assigns no declared key; _params.py defines no NamedTuple class
    # of run-parameter leaves by hand (only Params itself, whose groups are generated)
    declared = {names.GROUP_OF.get(f.name, f.name) for f in names.RUN_FIELDS} | {
        v.name for v in names.VECTORS
    }
    tree = ast.parse((ROOT / "closed_loop" / "_config.py").read_text())
    body = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "SimConfig").body
    written = {n.target.id for n in body if isinstance(n, ast.AnnAssign)} | {
        t.id
        for n in body
        if isinstance(n, ast.Assign)
        for t in n.targets
        if isinstance(t, ast.Name)
    }
    assert written & declared == set()
    tree = ast.parse((ROOT / "closed_loop" / "_params.py").read_text())
    classes = [n.name for n in tree.body if isinstance(n, ast.ClassDef)]
    assert classes == ["Params"]


def test_to_params_puts_every_number_where_its_declaration_says():
    # distinct values per field, then each Params leaf must hold exactly its sources' values
    rp = RunParams(**{f: np.asarray(i + 1.0) for i, f in enumerate(RunParams._fields)})
    cfg = SimConfig()
    vec = vector_leaves(cfg)
    p = to_params(rp, vec, plant="plant", model="model")
    assert p.plant == "plant" and p.model == "model"
    seen = set()
    for group, leaves in names.PARAMS_GROUPS.items():
        sub = getattr(p, group)
        assert sub._fields == tuple(leaves), group
        for leaf, sources in leaves.items():
            value = np.asarray(getattr(sub, leaf))
            if sources[0] in names.VECTOR_FIELDS:
                want = np.asarray(getattr(cfg, sources[0]), float)
            else:
                want = np.asarray([getattr(rp, s) for s in sources]).reshape(value.shape)
            np.testing.assert_array_equal(value, want, err_msg=f"{group}.{leaf}")
            seen |= set(sources)
    trimmed = {f.name for f in names.RUN_FIELDS if f.group == "condition"}
    assert seen == (set(RunParams._fields) - trimmed) | set(names.VECTOR_FIELDS)
    assert trimmed == {"eas_kt", "altitude_ft"}
    assert set(Params._fields) == set(names.PARAMS_GROUPS) | {"plant", "model"}
    assert len(VectorLeaves._fields) == len(names.VECTORS)


def test_the_config_reference_rows_are_the_declarations():
    by_key = {r["key"]: r for r in rows()}
    for f in names.RUN_FIELDS:
        key = names.GROUP_OF.get(f.name, f.name)
        assert by_key[key]["unit"] == f.unit, key
        assert by_key[key]["what"].startswith(names.field_of(key).label), key
    for v in names.VECTORS:
        r = by_key[v.name]
        assert (r["unit"], r["what"], r["allowed"]) == (v.unit, v.label, v.allowed), v.name
    assert by_key["pe_window_s"]["default"] == "[0, inf]" and math.isinf(SimConfig().pe_window_s[1])
