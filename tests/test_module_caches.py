"""The module-level caches are bounded and resettable (issue 17 item 7): the host-side memo of
flight-condition numbers keeps at most CACHE_SIZE conditions, least recently used out first,
and still gives every row its own condition's numbers; the margins' trace counter resets."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
from conftest import LINEAR_SWEEP_CONFIG

from hafc_jax.closed_loop import _numbers, clear_condition_cache, condition_numbers, load_config


def _structure(tmp_path):
    from hafc_jax.closed_loop import Structure  # noqa: F401  (the public name exists)
    from hafc_jax.tuning.tuner import structure_of

    (tmp_path / "lin.toml").write_text(LINEAR_SWEEP_CONFIG)
    return structure_of(load_config(tmp_path / "lin.toml"))


def test_the_condition_memo_is_bounded_lru_and_clears(tmp_path, monkeypatch):
    s = _structure(tmp_path)
    clear_condition_cache()
    assert len(_numbers._CACHE) == 0
    monkeypatch.setattr(_numbers, "CACHE_SIZE", 2)
    eas = np.array([80.0, 90.0, 100.0, 80.0])
    first = condition_numbers(s, eas, np.full(4, 1000.0), np.zeros(4, int))
    assert [k[1] for k in _numbers._CACHE] == [90.0, 100.0]  # three seen, the first out
    again = condition_numbers(s, eas, np.full(4, 1000.0), np.zeros(4, int))
    # 90 and 100 kt were used (most recent: 100), 80 kt solved again: 90 kt is out
    assert [k[1] for k in _numbers._CACHE] == [100.0, 80.0]
    leaves = zip(jax.tree_util.tree_leaves(first), jax.tree_util.tree_leaves(again), strict=True)
    for a, b in leaves:  # every row still its condition's numbers
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    clear_condition_cache()
    assert len(_numbers._CACHE) == 0


def test_the_margins_trace_counter_resets():
    from hafc_jax.analysis import reset_trace_counts
    from hafc_jax.analysis.margins import TRACE_COUNTS

    TRACE_COUNTS["fast"] += 5
    reset_trace_counts()
    assert TRACE_COUNTS == {"fast": 0, "eig": 0, "auto": 0}


_COUNT_COMPILES = """
import collections, json, sys
import hafc_jax; hafc_jax.enable_x64()
import jax, jax.monitoring
import numpy as np
names = collections.Counter()
def listen(event, secs, fun_name=None, **_):
    if event == "/jax/core/compile/backend_compile_duration":
        names[str(fun_name)] += 1
jax.monitoring.register_event_duration_secs_listener(listen)
from hafc_jax.closed_loop import condition_numbers, load_config, structure
s = structure(load_config(sys.argv[1]))
condition_numbers(s, np.array([100.0]), np.array([800.0]), np.array([4]))
print(json.dumps(names))
"""


def test_solving_a_condition_compiles_the_trim_and_the_linearisation_only():
    """Regression guard (a count, not a reference value): a fresh process that solves one GTM
    condition (no disk caches) compiles the trim and the linearisation once each, and at most
    two small host-side operations beside them (4 compilations in all, counted 2026-12-25). Under
    ``jax.ensure_compile_time_eval`` (before 2026-12-25) every constant-only operation inside
    the trims' traces was folded eagerly, each a small XLA program of its own: 174 compilations
    for the same work (docs/benchmarks.md, "Start-up")."""
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "HAFC_JAX_CACHE": "0", "JAX_PLATFORMS": "cpu"}
    out = subprocess.run(
        [sys.executable, "-c", _COUNT_COMPILES, str(root / "configs" / "gtm_damaged_wing.toml")],
        env=env, capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    names = json.loads(out.stdout.strip().splitlines()[-1])
    assert names.get("jit(_trim)", 0) == 1 and names.get("jit(_linearize_one)", 0) == 1, names
    # and at most the two host-side operations of linearize's damage flag (k > 0, as float)
    assert sum(names.values()) <= 4, names
