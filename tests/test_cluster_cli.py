"""`hafc sweep --cluster` without Dask installed (it is the optional extra `.[cluster]`): one
line naming what to install, exit 2, before anything is built or written. Runs with or without
Dask (the import is blocked here); the cluster sweeps themselves: tests/test_cluster_sweep.py."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from hafc_jax.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
SPEC = f"""
name = "nodask"
base = "{ROOT / "configs" / "linear_damaged_wing.toml"}"
[overrides]
linear_model = "nasa_synthetic"
duration_s = 0.5
[grid]
gamma = [0.0, 10.0]
"""


@pytest.fixture
def spec(tmp_path):
    p = tmp_path / "nodask.toml"
    p.write_text(SPEC)
    return p


@pytest.mark.parametrize("where", ["local:2", "tcp://127.0.0.1:8786"])
def test_cluster_without_dask_is_one_line_naming_the_extra(
    where, spec, tmp_path, monkeypatch, capsys
):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    out = tmp_path / "o.h5"
    code = main(["sweep", str(spec), "-o", str(out), "--cluster", where, "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "\n" not in err and 'pip install -e ".[cluster]"' in err and "Dask" in err
    assert not out.exists() and not list(tmp_path.glob("o.h5*"))


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--block-size", "8"], "--block-size and --shard-dir go with --cluster"),
        (["--cluster", "local:2", "--block-size", "0"], "--block-size must be a positive"),
    ],
)
def test_cluster_options_are_checked(extra, message, spec, tmp_path, capsys):
    if "--cluster" in extra:
        pytest.importorskip("distributed")
    out = tmp_path / "o.h5"
    code = main(["sweep", str(spec), "-o", str(out), "--no-progress", *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and "\n" not in err
    assert not out.exists()
