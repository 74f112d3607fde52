"""The package's import graph (issue 17 item 7), read from the source with ``ast``, function-level
imports included: no import circles between modules, no package importing one of a higher layer
(docs/design.md "Layers"), and no private module (``_name``) imported from another package."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "hafc_jax"

# lowest first; a package may import its own layer's and lower ones (docs/design.md "Layers")
LAYERS = {
    "_fields": 0, "linalg3": 0, "_textfile": 0, "_lazy": 0, "host_devices": 0, "host_arrays": 0,
    "laws": 1, "metrics": 1, "parameters": 2, "scenario_set": 3,
    "aircraft": 3, "control": 3, "plant": 4, "cache": 4,
    "analysis": 5, "io": 6, "closed_loop": 6, "tuning": 7, "sweep": 8, "export": 9,
    "plotting": 10, "explore": 10, "studies": 11, "cli": 12, "docs_config": 12, "docs_api": 12,
}  # fmt: skip


def _modules() -> dict[str, tuple[Path, list[str]]]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = ["hafc_jax", *p.relative_to(ROOT).with_suffix("").parts]
        pkg = parts[:-1]
        if parts[-1] == "__init__":
            parts = pkg
        out[".".join(parts)] = (p, pkg)
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, (path, pkg) in mods.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names if a.name.startswith("hafc_jax")}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg[: len(pkg) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                if not mod.startswith("hafc_jax"):
                    continue
                for a in node.names:  # ``from pkg import module`` names the module
                    sub = f"{mod}.{a.name}"
                    targets.add(sub if sub in mods else mod)
        graph[name] = {t for t in targets if t in mods and t != name}
    return graph


def _cycles(graph):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


GRAPH = _graph()


def test_the_graph_is_read():
    # a few edges known from the source, so an empty graph cannot pass
    assert "hafc_jax.closed_loop" in GRAPH["hafc_jax.tuning.tuner"]
    assert "hafc_jax.analysis.aircraft_loop" in GRAPH["hafc_jax.analysis.aircraft_margins"]
    assert len(GRAPH) > 100


def test_no_import_circles():
    assert _cycles(GRAPH) == []


def test_the_cycle_finder_finds_one():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_every_package_has_a_layer_and_imports_none_above_its_own():
    packages = {_package(m) for m in GRAPH} - {""}
    assert packages <= set(LAYERS), packages - set(LAYERS)
    bad = sorted(
        (m, t)
        for m, ts in GRAPH.items()
        for t in ts
        if _package(m) and _package(t) and LAYERS[_package(t)] > LAYERS[_package(m)]
    )
    assert bad == []


def test_no_private_module_is_imported_from_another_package():
    bad = []
    for m, ts in GRAPH.items():
        for t in ts:
            private = [p for p in t.split(".")[1:] if p.startswith("_") and p != "__init__"]
            if (
                private
                and _package(t) != _package(m)
                and _package(t) not in ("_fields", "_textfile", "_lazy")
            ):
                bad.append((m, t))
    assert sorted(bad) == []


def test_the_analysis_and_the_tuner_import_no_hdf5():
    import subprocess
    import sys

    code = ("import sys, hafc_jax.analysis, hafc_jax.closed_loop, hafc_jax.tuning\n"
            "print('h5py' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
