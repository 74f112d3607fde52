"""docs/api.md: the public API reference is what ``hafc_jax.docs_api`` writes from the packages'
own re-exports (issue 17 item 7: a documented public API, every public name with an entry)."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

from hafc_jax.docs_api import PACKAGES, render

ROOT = Path(__file__).resolve().parents[1]


def _reexports(init: Path) -> set[str]:
    """The names an ``__init__.py`` re-exports, read here from its source (not the generator)."""
    tree = ast.parse(init.read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            names |= {a.name for a in node.names if a.asname == a.name}
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            names |= set(ast.literal_eval(node.value))
    return names


def test_docs_api_md_is_what_the_generator_writes(monkeypatch):
    from conftest import REAL_ENABLE_COMPILATION_CACHE

    import hafc_jax.cache

    # conftest stands a no-op in for it (the suite's own cache setting): document the real one
    monkeypatch.setattr(hafc_jax.cache, "enable_compilation_cache", REAL_ENABLE_COMPILATION_CACHE)
    assert (ROOT / "docs" / "api.md").read_text() == render(), (
        "docs/api.md is stale: python -m hafc_jax.docs_api"
    )


def test_every_public_name_of_every_package_has_an_entry_that_resolves():
    text = (ROOT / "docs" / "api.md").read_text()
    sections = dict(re.findall(r"## `([\w.]+)`: [^\n]*\n(.*?)(?=\n## |\Z)", text, re.S))
    inits = sorted((ROOT / "hafc_jax").glob("*/__init__.py"))
    with_exports = {f"hafc_jax.{p.parent.name}": _reexports(p) for p in inits if _reexports(p)}
    assert set(with_exports) <= set(PACKAGES), set(with_exports) - set(PACKAGES)
    for package, names in with_exports.items():
        listed = set(re.findall(r"^\| `(\w+)` \|", sections[package], re.M))
        assert listed == names, (package, names ^ listed)
        mod = importlib.import_module(package)
        for name in names:
            getattr(mod, name)  # the entry names something real
    top = set(re.findall(r"^\| `(\w+)` \|", sections["hafc_jax"], re.M))
    assert {"open_sweep", "open_tune", "enable_x64"} <= top
    for row in re.findall(r"^\| `\w+` \| (?:class|function|module) \| (.*) \|$", text, re.M):
        assert row.strip(), "a class or function without a docstring"
