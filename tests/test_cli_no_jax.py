"""Issue 10 item 3 (no cold start where none is needed): `hafc --help` and `hafc inspect` never
import JAX; commands that do run JAX get float64 and the persistent compilation cache from the
entry point, through JAX's environment variables."""

import subprocess
import sys

from test_sweep_fake import run_fake_sweep

SPEC = 'name = "fake"\nbase = "unused.toml"\n[grid]\ngamma = [0.0, 1.0, 2.0]\n'


def _py(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_help_and_inspect_do_not_import_jax(tmp_path):
    path = tmp_path / "f.h5"
    run_fake_sweep(path, SPEC)
    out = _py(
        "import sys\nfrom hafc_jax.cli.main import main\n"
        f"code = main(['inspect', {str(path)!r}])\n"
        "print('JAX', 'jax' in sys.modules, code)"
    )
    assert out.returncode == 0, out.stderr
    assert "done: 3/3" in out.stdout or "3/3" in out.stdout, out.stdout
    assert out.stdout.strip().endswith("JAX False 0"), out.stdout
    out = _py(
        "import sys\nfrom hafc_jax.cli.main import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print('JAX', 'jax' in sys.modules)"
    )
    assert out.stdout.strip().endswith("JAX False"), out.stdout + out.stderr


def test_the_entry_point_sets_float64_and_the_compilation_cache(tmp_path):
    out = _py(
        "import os\n"
        f"os.environ['HAFC_JAX_CACHE_DIR'] = {str(tmp_path)!r}\n"
        "from hafc_jax.cli.main import _jax_defaults\n_jax_defaults()\n"
        "import jax\nprint(jax.config.jax_enable_x64, jax.config.jax_compilation_cache_dir)"
    )
    assert out.returncode == 0, out.stderr
    x64, folder = out.stdout.split()
    assert x64 == "True" and folder == str(tmp_path / "jax")
