import os
import tempfile

import jax
import pytest

import hafc_jax

# what the `hafc` entry point does: importing the package itself changes no global state
hafc_jax.enable_x64()
assert jax.config.jax_enable_x64
# the on-disk caches (trims, compilations) of this test session live in a fresh folder, shared
# by the tests and the CLI subprocesses they start, never in the user's own cache
os.environ.setdefault("HAFC_JAX_CACHE_DIR", tempfile.mkdtemp(prefix="hafc-test-cache-"))

# JAX's persistent compilation cache in that folder, for the test process as for the CLI
# subprocesses and cluster workers: tests/run gives its pytest processes (and their xdist
# workers) one folder, so a program the first compiles the later ones read back (JAX keys an
# entry by the program, the compile options and the versions: what is read is what a
# compilation would make). Turned on
# once here; the in-process `hafc` calls leave it as it is (the no-op below), so a test's own
# HAFC_JAX_CACHE_DIR never moves it mid-session.
import hafc_jax.cache as _cache  # noqa: E402
import hafc_jax.cache.compilation as _compilation  # noqa: E402

# the real function, for the tests of it (tests/test_aircraft_cache.py)
REAL_ENABLE_COMPILATION_CACHE = _compilation.enable_compilation_cache
REAL_ENABLE_COMPILATION_CACHE()
_cache.enable_compilation_cache = _compilation.enable_compilation_cache = lambda *a, **k: None

# The fault tests' cluster (tests/test_cluster_faults.py and the killed-client test of
# tests/test_cluster_sweep.py): `hafc sweep --cluster local:4`'s own LocalCluster (one-thread
# workers, one JAX device each, under nannies), started once for the session when first asked
# for, whose scheduler gives up on a worker silent for 8 s (60 s in `hafc sweep`) so that the
# SIGSTOP test is short.
CLUSTER4_WORKER_TTL_S = 8


@pytest.fixture(scope="session")
def cluster4():
    from hafc_jax.sweep.cluster import _open_client

    client, close = _open_client("local:4", worker_ttl=f"{CLUSTER4_WORKER_TTL_S}s")
    client.wait_for_workers(4, timeout=120)
    yield client
    close()


# A real, analysed sweep of the linear plant (3 x 2 Gamma x mu, 2.5 s: the doublet starts at
# 1 s; with histories), made once
# for the session by `hafc sweep` + `hafc analyze`: the explore tests read it
# (tests/test_explore_dataset.py, tests/test_explore_report.py).
LINEAR_SWEEP_CONFIG = """
plant = "linear"
dt = 0.01
duration_s = 2.5
save_every = 5
direct = true
kp = [2.0, 3.0, 4.0]
ki = [2.5, 3.0, 1.5]
"""


@pytest.fixture(scope="session")
def linear_analysed_sweep(tmp_path_factory):
    from hafc_jax.cli.main import main

    d = tmp_path_factory.mktemp("linear_sweep")
    (d / "lin.toml").write_text(LINEAR_SWEEP_CONFIG)
    spec = d / "lin_spec.toml"
    spec.write_text(
        'name = "lin"\nbase = "lin.toml"\n[grid]\ngamma = [0.0, 10.0, 1000.0]\nmu = [0.0, 0.5]\n'
    )
    out = d / "lin.h5"
    assert main(["sweep", str(spec), "-o", str(out), "--no-progress"]) == 0
    assert main(["analyze", str(out)]) == 0
    return out


# HAFC_TEST_COMPILE_LOG=DIR: where each test's time goes (tests/_compile_log.py); off by default
from _compile_log import register as _register_compile_log  # noqa: E402

_COMPILE_LOG = _register_compile_log()

if _COMPILE_LOG is not None:

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        _COMPILE_LOG.start(item.nodeid)
        yield
        _COMPILE_LOG.stop()

    def pytest_sessionfinish(session):
        _COMPILE_LOG.write(os.environ.get("PYTEST_XDIST_WORKER", "main"))
