"""What the README says of the main job equals the job's own spec and config (issue 22: the
README said the doublet runs 1-9 s where the config runs it 1-5 s)."""

from __future__ import annotations

import re
from pathlib import Path

from hafc_jax.closed_loop import load_config
from hafc_jax.sweep.spec import default_map_spec, resolve_base

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_gives_the_main_jobs_doublet_window_and_horizon():
    text = " ".join(README.read_text().split())
    m = re.search(r"\*\*(\d+) s\*\* \(the doublet, (\d+)-(\d+) s,", text)
    assert m, "the README no longer states the main job's horizon and doublet window"
    spec = default_map_spec()
    cfg = load_config(resolve_base(spec.base), dict(spec.overrides), parse_strings=False)
    end = cfg.doublet_start_s + 2 * cfg.doublet_half_period_s
    assert (float(m[1]), float(m[2]), float(m[3])) == (cfg.duration_s, cfg.doublet_start_s, end)
