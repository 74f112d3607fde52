"""A study's two files: its numbers as JSON and its table as markdown, side by side."""

from __future__ import annotations

import json
from pathlib import Path


def write_study(study: dict, out_dir: str | Path, stem: str, markdown) -> list[Path]:
    """``out_dir/stem.json`` and ``out_dir/stem.md`` (``markdown(study)``); the folder made."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    js, md = out / f"{stem}.json", out / f"{stem}.md"
    js.write_text(json.dumps(study, indent=1, default=float) + "\n")
    md.write_text(markdown(study))
    return [js, md]
