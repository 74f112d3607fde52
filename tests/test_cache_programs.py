"""Traced programs on disk (hafc_jax/cache/programs.py): the stored program gives the plain
jit's bytes, a later process loads it instead of tracing, and a damaged, foreign or stale file
is never used."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from hafc_jax.cache import programs
from hafc_jax.closed_loop import default_params, inputs, load_config, stack_params, structure
from hafc_jax.closed_loop._simulate import _compiled_batch
from hafc_jax.tuning.gradient import gradient_function

ROOT = Path(__file__).resolve().parents[1]
# the doublet at once: the top of the Gamma grid diverges within the short horizon
SOON = {"doublet_start_s": 0.02, "doublet_half_period_s": 0.05, "direct": True}
LINEAR = load_config(ROOT / "configs" / "linear_damaged_wing.toml").model_copy(
    update={**SOON, "duration_s": 0.3, "indirect": "rls", "linear_model": "nasa_synthetic"}
)
GTM = load_config(ROOT / "configs" / "gtm_damaged_wing.toml").model_copy(
    update={**SOON, "duration_s": 0.2, "indirect": "none"}
)


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def _bitwise(a, b) -> bool:
    la, lb = _leaves(a), _leaves(b)
    return len(la) == len(lb) and all(
        x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        for x, y in zip(la, lb, strict=True)
    )


def _batch_args(cfg, gammas):
    rp = stack_params([default_params(cfg, gamma=g) for g in gammas])
    tables, vectors, cn = inputs(cfg, rp)
    return tables, vectors, rp, cn


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The programs in a folder of their own (the session's trims stay where they are)."""
    monkeypatch.setenv("HAFC_JAX_CACHE", "1")
    monkeypatch.setattr(programs, "programs_dir", lambda: tmp_path / "programs")
    return tmp_path / "programs"


def _fresh(cfg) -> programs.DiskProgram:
    """A new program object (no memory of earlier calls) for the batch run of ``cfg``."""
    p = _compiled_batch(structure(cfg))
    return programs.DiskProgram(p.fn, p.name, p.key)


@pytest.mark.parametrize("cfg", [GTM, LINEAR], ids=["gtm_direct", "linear_rls"])
def test_the_stored_program_gives_the_plain_jits_bytes(cache, cfg):
    # the top Gamma diverges within the horizon: NaN-bearing rows are compared as bytes too
    args = _batch_args(cfg, np.logspace(0, 9, 8))
    prog = _fresh(cfg)
    stored = prog(*args)
    assert len(list(cache.glob("*.jaxprog"))) == 1
    assert _bitwise(stored, prog.jitted(*args))
    status = np.asarray(stored.metrics.status)
    assert (status == 0).any() and (status != 0).any(), status
    again = _fresh(cfg)  # loads the file
    before = dict(programs.STATS)
    assert _bitwise(again(*args), stored)
    assert programs.STATS["loaded"] == before["loaded"] + 1
    assert programs.STATS["exported"] == before["exported"]


def test_the_stored_gradient_gives_the_plain_jits_bytes(cache):
    s = structure(LINEAR)
    fn = gradient_function(s, ("gamma", "mu"), ("log", "linear"), ("objective",))
    rp = default_params(LINEAR)
    tables, vectors, cn = inputs(LINEAR, rp)
    x = jax.numpy.asarray([np.log(300.0), 0.2])
    stored = programs.DiskProgram(fn.fn, fn.name, fn.key)(x, rp, tables, vectors, cn)
    assert _bitwise(stored, fn.jitted(x, rp, tables, vectors, cn))
    # and the Jacobian is a derivative: central differences of the stored values
    h = 1e-5
    fd = [
        (fn(x.at[i].add(h), rp, tables, vectors, cn)[0] - fn(x.at[i].add(-h), rp, tables,
         vectors, cn)[0])[0] / (2 * h)
        for i in range(2)
    ]  # fmt: skip
    np.testing.assert_allclose(np.asarray(stored[1])[0], fd, rtol=1e-5)


def test_the_analysis_programs_on_disk_give_the_plain_jits_bytes(cache):
    # analysis.margins._compiled (static: the method) and analysis.batch._analysis_core
    # (static: the law, its extra parameters) are DiskJits: one stored program per static
    # combination, each the bytes of jax.jit with the same static arguments
    import importlib

    margins = importlib.import_module("hafc_jax.analysis.margins")  # the module, not the function
    batch = importlib.import_module("hafc_jax.analysis.batch")
    rng = np.random.default_rng(3)
    num, den = rng.normal(size=(16, 4)), rng.normal(size=(16, 4))
    den[:, 0] = 1.0
    # fresh objects (no memory of earlier calls in this process), as _fresh does
    fresh_margins = programs.DiskJit(margins._compiled.fn, "analysis.margins", (2,))
    fresh_core = programs.DiskJit(batch._analysis_core.fn, "analysis.batch", (0, 1))
    for method in ("fast", "eig"):
        plain = jax.jit(margins._compiled.fn, static_argnums=2)(num, den, method)
        assert _bitwise(fresh_margins(num, den, method), plain), method
    n = 8
    p = {k: np.ascontiguousarray(np.broadcast_to(v, (n, 3))) for k, v in {
        "kp": 2.0, "ki": 1.0, "gamma": rng.uniform(10, 1e4, (n, 1)), "mu": 0.1, "lam": 1.0,
        "r": 10.0, "alpha0": 0.3, "alpha1": 0.05, "gamma_pe": 0.2}.items()}  # fmt: skip
    for law in ("direct", "hybrid_rls"):
        plain = jax.jit(batch._analysis_core.fn, static_argnums=(0, 1))(law, (), p)
        assert _bitwise(fresh_core(law, (), p), plain), law
    assert len(list(cache.glob("*.jaxprog"))) == 4  # two methods, two laws
    with pytest.raises(ValueError, match="static_argnums"):
        programs.DiskJit(batch._analysis_core.fn, "x", (-1,))


def test_a_program_for_the_cpu_is_exported_for_the_cpu(monkeypatch):
    # the analysis and the margins run on the CPU beside a GPU: their arguments on a CPU
    # device while the default backend is not the CPU name the platform to export for
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    cpu = jax.devices("cpu")[0]
    assert programs._platform([jax.device_put(np.ones(2), cpu), 3]) == "cpu"
    assert programs._platform([np.ones(2)]) is None  # NumPy leaves: the default device's
    monkeypatch.undo()
    assert programs._platform([jax.device_put(np.ones(2), cpu)]) is None  # a CPU backend


CHILD = """
import json, sys
import numpy as np
import hafc_jax
hafc_jax.enable_x64()
from hafc_jax.cache import enable_compilation_cache, programs
enable_compilation_cache(0.0)  # as the CLI does: the children after the first compile nothing
import hafc_jax.closed_loop._simulate as sim
from hafc_jax.closed_loop import default_params, load_config, simulate_batch, stack_params
traced = []
real = sim.run_condition
sim.run_condition = lambda *a: (traced.append(1), real(*a))[1]  # called only by a trace
cfg = load_config(sys.argv[1]).model_copy(update={
    "duration_s": 0.3, "direct": True, "linear_model": "nasa_synthetic",
    "doublet_start_s": 0.02, "doublet_half_period_s": 0.05})
rp = stack_params([default_params(cfg, gamma=g) for g in (1.0, 10.0, 1e3)])
m = simulate_batch(cfg, rp).metrics
print(json.dumps({"stats": programs.STATS, "traced": len(traced),
                  "ise": np.asarray(m.ise).tobytes().hex()}))
"""


def _child(env_dir: Path, extra: dict | None = None) -> dict:
    import os

    env = {**os.environ, "HAFC_JAX_CACHE_DIR": str(env_dir), "HAFC_JAX_CACHE": "1"}
    env.update(extra or {})
    cfg = str(ROOT / "configs" / "linear_damaged_wing.toml")
    p = subprocess.run([sys.executable, "-c", CHILD, cfg], env=env, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_a_later_process_loads_the_program_instead_of_tracing(tmp_path):
    first = _child(tmp_path)
    assert first["stats"]["exported"] == 1 and first["traced"] >= 1
    second = _child(tmp_path)
    assert second["stats"] == {"exported": 0, "loaded": 1, "traced": 0}
    assert second["traced"] == 0  # the closed loop's Python never ran
    assert second["ise"] == first["ise"]
    assert np.all(np.frombuffer(bytes.fromhex(first["ise"])) > 0)  # the doublet was flown
    # a damaged file is not used: traced again, rewritten, the same bytes
    (path,) = (tmp_path / "programs").glob("*.jaxprog")
    path.write_bytes(path.read_bytes()[:1000])
    assert programs._load(path) is None
    third = _child(tmp_path)
    assert third["stats"]["exported"] == 1 and third["traced"] >= 1
    assert third["ise"] == first["ise"]
    assert programs._load(path) is not None
    # switched off: the plain jit, nothing written
    off = tmp_path / "off"
    assert _child(off, {"HAFC_JAX_CACHE": "0"})["stats"] == {
        "exported": 0, "loaded": 0, "traced": 0
    }  # fmt: skip
    assert not (off / "programs").exists()


def test_the_file_name_holds_the_key_the_signature_and_the_code(cache, monkeypatch):
    prog = _fresh(LINEAR)
    args = _batch_args(LINEAR, [1.0, 2.0])
    leaves, tree = jax.tree_util.tree_flatten(args)
    sig = (tree, programs._signature(leaves), jax.default_backend())
    d = prog.digest(sig)
    other_key = programs.DiskProgram(prog.fn, prog.name, structure(GTM))
    assert other_key.digest(sig) != d
    wider = _batch_args(LINEAR, [1.0, 2.0, 3.0])
    leaves3, tree3 = jax.tree_util.tree_flatten(wider)
    assert prog.digest((tree3, programs._signature(leaves3), sig[2])) != d
    monkeypatch.setattr(programs, "package_digest", lambda: "another version of the engine")
    assert prog.digest(sig) != d


def test_a_call_under_a_trace_uses_the_plain_jit(cache):
    """Under a trace (a user's jit, grad or vmap of a run) the plain jit runs and nothing is
    stored; the derivatives through it are tested against central differences elsewhere
    (tests/test_closed_loop_batch.py)."""
    prog = _fresh(LINEAR)
    tables, vectors, rp, cn = _batch_args(LINEAR, [10.0, 20.0])
    shapes = jax.eval_shape(lambda g: prog(tables, vectors, rp._replace(gamma_q=g), cn),
                            rp.gamma_q)  # fmt: skip
    assert shapes.metrics.ise.shape == (2, 3)
    assert not cache.exists() or not list(cache.glob("*.jaxprog"))
