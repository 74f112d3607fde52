"""The adaptive laws as objects (issue 17): the config's names, the keys before them, the
registry, and the loop's independence from which laws run."""

import pytest

from hafc_jax import parameters as names
from hafc_jax.closed_loop import ConfigError, load_config, structure
from hafc_jax.laws import LAWS, Law

GTM = "configs/gtm_damaged_wing.toml"


@pytest.mark.parametrize(
    "old, new",
    [
        ({"direct": True, "indirect": "none"}, ["direct"]),
        ({"direct": True, "indirect": "rls"}, ["direct", "rls"]),
        ({"direct": False, "indirect": "lyapunov"}, ["lyapunov"]),
        ({"direct": False, "indirect": "none"}, []),
    ],
)
def test_the_keys_before_laws_name_the_same_structure(old, new):
    a = load_config(GTM, old, parse_strings=False)
    b = load_config(GTM, {"direct": False, "indirect": "none", "laws": new}, parse_strings=False)
    assert a.law_names == tuple(new) == b.law_names
    assert structure(a) == structure(b) and hash(structure(a)) == hash(structure(b))


def test_laws_replaces_direct_and_indirect():
    cfg = load_config(GTM, {"direct": True, "indirect": "rls", "laws": ["lyapunov"]},
                      parse_strings=False)  # fmt: skip
    assert structure(cfg).law_names == ("lyapunov",)


@pytest.mark.parametrize("bad, words", [(["drect"], "did you mean 'direct'"),
                                        (["direct", "direct"], "named twice")])  # fmt: skip
def test_a_bad_law_name_is_one_line(bad, words):
    with pytest.raises(ConfigError, match=words) as exc:
        load_config(GTM, {"laws": bad}, parse_strings=False)
    assert "\n" not in str(exc.value)


def test_every_registered_law_is_a_complete_hashable_object():
    for name, law in LAWS.items():
        assert isinstance(law, Law) and law.name == name
        assert hash(law) == hash(type(law)()) and law == type(law)()
        assert law.slot in ("direct", "model")
        for f in law.fields:  # its own parameters are run parameters, config keys, learning
            assert names.FIELDS[f.name] == f and f.group == "learning"
        for r in law.reads:
            assert r in names.FIELDS or r in names.AXIS_GROUPS, (
                name,
                r,
            )  # kp_q, or gamma (p, q, r)
        assert law.learning_rate is None or law.learning_rate in law.reads


def test_the_analysis_reads_the_laws_of_a_stored_config():
    """`hafc analyze` reads the law from a results file's config_json: `laws` first, then the
    keys before it (a file of a `laws = ["ocm"]` sweep on a `direct = true` base is OCM)."""
    import json

    from hafc_jax.analysis.excitation import config_law
    from hafc_jax.cli._analyze import sweep_config

    cfg = load_config(GTM, {"laws": ["ocm"]}, parse_strings=False)
    stored = json.loads(cfg.model_dump_json())
    assert stored["direct"] is True and config_law(stored) == ("ocm",) == config_law(cfg)

    class Res:
        path = "f.h5"

        def attr(self, name):
            return json.dumps(stored)

    assert config_law(sweep_config(Res())) == ("ocm",)
    old = {**stored, "laws": []}
    assert config_law(sweep_config(type("R", (Res,), {"attr": lambda s, n: json.dumps(old)})()))\
        == "direct"  # fmt: skip
    with pytest.raises(ValueError, match="exactly one of them"):
        config_law({**stored, "laws": ["direct", "lyapunov"]})


def test_a_law_beyond_the_paper_is_named_only_in_its_file_and_its_registry_line():
    """What "one file plus one registry line" means, for every law beyond the paper (the paper's
    three also have their math in control/): no module of hafc_jax/ but the law's own file and
    the registry imports it (a statement, or a dotted path in a string: ``lazy(...)``,
    ``importlib.import_module(...)``), reaches it as an attribute (``laws.ocm``), names its class
    or holds its name as a string; studies/ may name it, as a config does (the law comparison
    says which laws it compares)."""
    import ast
    import importlib
    from pathlib import Path

    from hafc_jax.laws import registry

    root = Path(__file__).resolve().parents[1] / "hafc_jax"
    beyond = [m for m in registry._MODULES if m not in ("direct", "lyapunov", "rls")]
    assert {"sigma", "ocm", "deadzone"} <= set(beyond)
    for m in beyond:
        law = importlib.import_module(f"hafc_jax.laws.{m}").LAW
        own = root / "laws" / f"{m}.py"
        cls = type(law).__name__
        for path in sorted(root.rglob("*.py")):
            if path in (own, root / "laws" / "registry.py") or "studies" in path.parts:
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                named = set()
                if isinstance(node, ast.ImportFrom):  # from .laws.m import ..., from .m import
                    mods = [node.module or ""] + [f"{node.module}.{a.name}" for a in node.names]
                    named = {
                        x for x in mods if x.split(".")[-1] == m and "laws" in x + path.parent.name
                    }
                elif isinstance(node, ast.Import):
                    named = {a.name for a in node.names if a.name == f"hafc_jax.laws.{m}"}
                elif isinstance(node, ast.Name):  # its class (a variable may be `sigma`)
                    named = {cls} & {node.id}
                elif isinstance(node, ast.Attribute):  # laws.m, x.Class (`sc.sigma` is Dryden's)
                    base = node.value.attr if isinstance(node.value, ast.Attribute) else getattr(
                        node.value, "id", "")  # fmt: skip
                    named = {node.attr} & ({cls} | ({m} if base == "laws" else set()))
                elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                    v = node.value
                    named = {v} & {law.name, cls}
                    if v.endswith(f"laws.{m}") or f"laws.{m}." in v:  # a module path in a string
                        named.add(v)
                assert not named, (m, path.relative_to(root), node.lineno, named)
