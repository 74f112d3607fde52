"""Issue 11 items 5 and 7: docs/config.md is what the generator writes (so it cannot drift),
covers every SimConfig key with its real default and rule; --set takes table paths and
suggests the nearest key; relative config paths resolve from the working directory, then the
package, from any directory."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hafc_jax.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def test_docs_config_md_is_what_the_generator_writes():
    from hafc_jax.docs_config import render

    assert (ROOT / "docs" / "config.md").read_text() == render(), (
        "docs/config.md is stale: run python -m hafc_jax.docs_config"
    )


def _table():
    rows = {}
    for line in (ROOT / "docs" / "config.md").read_text().splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            rows[cells[0].strip("`")] = cells
    return rows


def test_every_key_with_its_default_and_rule():
    import math
    import tomllib

    from hafc_jax import parameters as names
    from hafc_jax.closed_loop import SimConfig

    rows = _table()
    assert set(rows) == set(SimConfig.model_fields)  # every key, nothing else
    cfg = SimConfig()
    for key, cells in rows.items():
        text = cells[3].strip("`")
        got = tomllib.loads(f"v = {text}")["v"] if text != "inf" else math.inf
        want = getattr(cfg, key)
        if isinstance(want, tuple):
            assert tuple(got) == pytest.approx(want, rel=1e-5), key
        elif isinstance(want, float):
            assert got == pytest.approx(want, rel=1e-5), key
        else:
            assert got == want, key
    for key, f in names.FIELDS.items():  # the stated rule is the one that is enforced
        if key not in rows:
            continue
        allowed = rows[key][4]
        if allowed == "finite, >= 0":
            assert names.rule_error(key, 0.0) is None and names.rule_error(key, -1e-9)
        elif allowed == "finite, > 0":
            assert names.rule_error(key, 1e-9) is None and names.rule_error(key, 0.0)
        elif allowed.startswith("integer 0"):
            assert names.rule_error(key, 6) is None and names.rule_error(key, 7)
        assert names.rule_error(key, math.nan) or f.integer, key
    # units of run parameters are the registry's
    assert rows["actuator_tau_s"][2] == "s" and rows["kp"][2] == "1/s"


def test_set_accepts_table_paths_and_suggests_the_nearest_key(tmp_path, capsys):
    from hafc_jax.closed_loop import ConfigError, load_config

    cfg = load_config(ROOT / "configs" / "linear_damaged_wing.toml",
                      overrides={"learning.gamma": 123.0}, parse_strings=False)  # fmt: skip
    assert cfg.gamma == (123.0, 123.0, 123.0)
    with pytest.raises(ConfigError, match=r"unknown config key 'gama' \(did you mean 'gamma'"):
        load_config(overrides={"gama": 1.0})
    spec = tmp_path / "s.toml"
    spec.write_text(f'name = "s"\nbase = "{ROOT / "configs" / "linear_damaged_wing.toml"}"\n'
                    "[grid]\ngamma = [0.0]\n")  # fmt: skip
    assert main(["sweep", str(spec), "-o", str(tmp_path / "x.h5"), "--set", "learnin.gama=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "did you mean 'gamma'" in err


def test_relative_config_paths_resolve_from_any_directory(tmp_path, monkeypatch):
    from hafc_jax.closed_loop import ConfigError, load_config

    monkeypatch.chdir(tmp_path)  # outside the checkout
    cfg = load_config("configs/gtm_damaged_wing.toml")  # found through the package
    assert cfg.plant == "gtm" and cfg.damage_case == 4
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "gtm_damaged_wing.toml").write_text('plant = "linear"\n')
    assert load_config("configs/gtm_damaged_wing.toml").plant == "linear"  # cwd first
    with pytest.raises((ConfigError, FileNotFoundError), match="not found"):
        load_config("configs/no_such.toml")


def test_the_readme_python_snippet_runs_from_another_directory(tmp_path):
    text = (ROOT / "README.md").read_text()
    start = text.index("```python\n", text.index("From Python")) + len("```python\n")
    code = text[start : text.index("```", start)]
    # the snippet as written, with a shorter horizon and without the batch (time)
    code = code.replace('{"duration_s": 10.0}', '{"duration_s": 0.5, "plant": "linear", '
                        '"linear_model": "nasa_synthetic"}')  # fmt: skip
    assert '"duration_s": 0.5' in code
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
