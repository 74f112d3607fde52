"""The on-disk trim cache and the compilation-cache switch (hafc_jax/cache, issue 10 item 3).

Every test works in its own cache folder (``HAFC_JAX_CACHE_DIR`` = a tmp_path), never in the
user's. One condition's trim is computed for real (it reuses the compiled ``trim`` and
``linearize`` of the process); the other tests count calls of the computation instead.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import REAL_ENABLE_COMPILATION_CACHE as enable_compilation_cache  # not the no-op

import hafc_jax.cache.trims as trims_module
from hafc_jax.aircraft import linearize, load_gtm, trim
from hafc_jax.cache import (
    cache_dir,
    cached_trim_and_linearize,
    trim_cache_key,
    trim_cache_path,
)

CONDITION = (100.0, 1000.0, 4)  # the study's condition (configs/gtm_damaged_wing.toml)


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("HAFC_JAX_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("HAFC_JAX_CACHE", raising=False)
    return tmp_path


@pytest.fixture
def counted(monkeypatch):
    """Counts calls of the real computation (a miss), passing them through."""
    calls = []
    real = trims_module._compute

    def compute(*args):
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(trims_module, "_compute", compute)
    return calls


def _leaves(result):
    return jax.tree.leaves(result)


def _assert_bitwise(a, b):
    la, lb = _leaves(a), _leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(la, lb, strict=True):
        assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes()


def test_hit_equals_miss_bitwise_and_equals_the_computation(folder, counted):
    miss = cached_trim_and_linearize(*CONDITION)
    assert len(counted) == 1
    path = trim_cache_path(*CONDITION)
    assert path.exists() and path.parent.parent == folder
    hit = cached_trim_and_linearize(*CONDITION)
    assert len(counted) == 1  # served from disk
    _assert_bitwise(miss, hit)
    # and both are what trim/linearize compute, bit for bit
    gtm = load_gtm()
    tr = trim(gtm, *CONDITION)
    direct = jax.tree.map(np.asarray, (tr, linearize(gtm, tr)))
    _assert_bitwise(jax.tree.map(np.array, direct), hit)
    assert bool(hit[0].converged)
    assert np.rad2deg(hit[0].controls.surfaces[0]) == pytest.approx(-8.05, abs=0.01)


def test_changed_key_misses(folder, counted, monkeypatch):
    cached_trim_and_linearize(*CONDITION)
    base = trim_cache_key(*CONDITION)
    # every part of the condition is in the key
    others = [(100.0 + 1e-9, 1000.0, 4, False), (100.0, 1001.0, 4, False),
              (100.0, 1000.0, 3, False), (100.0, 1000.0, 4, True)]  # fmt: skip
    assert len({base, *(trim_cache_key(*c) for c in others)}) == 5
    cached_trim_and_linearize(100.0, 1000.0, 3)
    assert len(counted) == 2
    # a new code version (an edited aircraft module) misses, and so do new model data
    monkeypatch.setattr(trims_module, "code_version", lambda: "edited")
    assert trim_cache_key(*CONDITION) != base
    cached_trim_and_linearize(*CONDITION)
    assert len(counted) == 3
    monkeypatch.setattr(trims_module, "model_data_hash", lambda: "other tables")
    cached_trim_and_linearize(*CONDITION)
    assert len(counted) == 4
    # the three versions lie side by side
    assert len(list((folder / "trims").glob("*.npz"))) == 4


def test_code_version_covers_the_aircraft_sources():
    # the code version changes with any byte of an aircraft module (hash of the sources)
    sources = sorted(trims_module._AIRCRAFT_DIR.glob("*.py"))
    assert {p.name for p in sources} >= {"aero.py", "engines.py", "trim.py", "linearize.py"}
    version = trims_module.code_version()
    trims_module.code_version.cache_clear()
    real = trims_module._sha256_files
    try:
        trims_module._sha256_files = lambda paths: real(paths) + "x"
        assert trims_module.code_version() != version
    finally:
        trims_module._sha256_files = real
        trims_module.code_version.cache_clear()
    assert trims_module.code_version() == version


@pytest.mark.parametrize("damage", ["garbage", "truncated", "other_key", "missing_field"])
def test_corrupt_file_is_ignored_and_rewritten(folder, counted, damage):
    good = cached_trim_and_linearize(*CONDITION)
    path = trim_cache_path(*CONDITION)
    raw = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"not an npz at all")
    elif damage == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "other_key":  # a valid file of another condition under this name
        cached_trim_and_linearize(100.0, 1000.0, 0)
        path.write_bytes(trim_cache_path(100.0, 1000.0, 0).read_bytes())
    else:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files if k != "lin.B_omega"}
        with open(path, "wb") as f:
            np.savez(f, **arrays)
    n = len(counted)
    again = cached_trim_and_linearize(*CONDITION)  # no exception: recomputed
    assert len(counted) == n + 1
    _assert_bitwise(good, again)
    assert path.read_bytes() != b"not an npz at all"
    hit = cached_trim_and_linearize(*CONDITION)  # rewritten: a hit again
    assert len(counted) == n + 1
    _assert_bitwise(good, hit)


def test_switched_off_reads_and_writes_nothing(folder, counted, monkeypatch):
    monkeypatch.setenv("HAFC_JAX_CACHE", "0")
    a = cached_trim_and_linearize(*CONDITION)
    b = cached_trim_and_linearize(*CONDITION)
    assert len(counted) == 2
    assert not any(folder.iterdir())
    _assert_bitwise(a, b)
    assert enable_compilation_cache() is None  # off as well, nothing changed
    assert not any(folder.iterdir())


def test_unwritable_folder_only_costs_the_cache(tmp_path, monkeypatch, counted):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("HAFC_JAX_CACHE_DIR", str(blocker))  # "trims" cannot be made under it
    result = cached_trim_and_linearize(*CONDITION)
    assert bool(result[0].converged) and len(counted) == 1


def test_cache_dir_default_and_override(monkeypatch, tmp_path):
    monkeypatch.delenv("HAFC_JAX_CACHE_DIR", raising=False)
    assert cache_dir() == Path.home() / ".cache" / "hafc_jax"
    monkeypatch.setenv("HAFC_JAX_CACHE_DIR", str(tmp_path / "x"))
    assert cache_dir() == tmp_path / "x"


def test_compilation_cache_writes_into_the_user_folder(tmp_path):
    # in a fresh process (the setting is global to a process): a compiled function lands in
    # $HAFC_JAX_CACHE_DIR/jax, and importing hafc_jax.cache does not import JAX
    code = (
        "import sys, hafc_jax.cache as c\n"
        "assert 'jax' not in sys.modules\n"
        "p = c.enable_compilation_cache(min_compile_time_s=0.0)\n"
        "import jax, jax.numpy as jnp\n"
        "assert jax.config.jax_compilation_cache_dir == str(p)\n"
        "jax.jit(lambda x: jnp.sin(x) * 2.0)(jnp.ones(3)).block_until_ready()\n"
        "print(p)\n"
    )
    env = {**os.environ, "HAFC_JAX_CACHE_DIR": str(tmp_path), "JAX_PLATFORMS": "cpu"}
    env.pop("HAFC_JAX_CACHE", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    folder = tmp_path / "jax"
    assert out.stdout.strip() == str(folder)
    assert any(folder.iterdir())
