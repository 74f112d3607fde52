"""The module-level caches are bounded and resettable (issue 17 item 7): the host-side memo of
flight-condition numbers keeps at most CACHE_SIZE conditions, least recently used out first,
and still gives every row its own condition's numbers; the margins' trace counter resets."""

from __future__ import annotations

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
