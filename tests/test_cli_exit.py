"""The `hafc` process ends when its command has (issue 22: a sweep's process lingered ~3 s
after printing its summary, in the interpreter's teardown): the exit code is the command's,
what it printed arrives whole, and the atexit handlers still run. Through the console script's
own entry point (`python -m hafc_jax.cli.main` calls it too)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from conftest import LINEAR_SWEEP_CONFIG

from hafc_jax.cli.main import main

ENTRY = ("import atexit, os\n"
         "atexit.register(lambda: open(os.environ['MARKER'], 'w').write('ran'))\n"
         "from hafc_jax.cli.main import entry; entry()")  # fmt: skip


def _run(argv, marker, cwd):
    """The command's lines as they come with their arrival times, the exit time, the result."""
    env = {**os.environ, "MARKER": str(marker)}
    p = subprocess.Popen([sys.executable, "-u", "-c", ENTRY, *argv], cwd=cwd, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    lines = []
    for line in p.stdout:
        lines.append((time.perf_counter(), line.rstrip("\n")))
    code = p.wait()
    return lines, time.perf_counter(), code


def test_a_sweep_exits_when_its_summary_is_printed(tmp_path):
    (tmp_path / "lin.toml").write_text(LINEAR_SWEEP_CONFIG)
    (tmp_path / "s.toml").write_text(
        'name = "x"\nbase = "lin.toml"\n[grid]\ngamma = [0.0, 100.0]\n'
    )
    lines, ended, code = _run(["sweep", "s.toml", "-o", "x.h5", "--no-progress"],
                              tmp_path / "atexit.txt", tmp_path)  # fmt: skip
    assert code == 0, lines
    assert "2 combinations run" in lines[-1][1]  # the summary line, whole, is the last
    lag = ended - lines[-1][0]
    print(f"exit {lag * 1e3:.0f} ms after the summary")  # informative (no timing asserted)
    assert (tmp_path / "atexit.txt").read_text() == "ran"
    assert (tmp_path / "x.h5").is_file() and main(["inspect", str(tmp_path / "x.h5")]) == 0


def test_the_entry_point_skips_the_interpreters_teardown_after_the_atexit_handlers(monkeypatch):
    # the mechanism (deterministic; the time it saves is measured in docs/benchmarks.md)
    import atexit

    from hafc_jax.cli import main as cli

    order = []

    class Exited(Exception):
        pass

    def fake_exit(code):
        order.append(("os._exit", code))
        raise Exited

    monkeypatch.setattr(cli, "main", lambda: 3)
    # (this process goes on: its JAX teardown stays registered)
    monkeypatch.setattr(cli, "_skip_jax_teardown", lambda: order.append(("skip JAX's", None)))
    monkeypatch.setattr(atexit, "_run_exitfuncs", lambda: order.append(("atexit", None)))
    monkeypatch.setattr("os._exit", fake_exit)
    try:
        cli.entry()
    except Exited:
        pass
    assert order == [("skip JAX's", None), ("atexit", None), ("os._exit", 3)]


def test_the_exit_code_is_the_commands(tmp_path):
    lines, _, code = _run(["inspect", "missing.h5"], tmp_path / "atexit.txt", tmp_path)
    assert code == 2 and "error" in lines[-1][1]
    assert (tmp_path / "atexit.txt").read_text() == "ran"


def test_the_entry_point_leaves_out_jaxs_teardown_handler_only():
    # JAX's clean_up (its caches cleared, its backends destroyed: memory the OS takes back at
    # os._exit) is unregistered: after the handlers the backend is still there, as it is not
    # without the skip; the other handlers run (the marker of the tests above)
    code = ("import atexit, os, sys, jax, jax._src.xla_bridge as xb\n"
            "from hafc_jax.cli.main import _skip_jax_teardown\n"
            "jax.numpy.zeros(1).block_until_ready()\n"
            "if sys.argv[1] == 'skip': _skip_jax_teardown()\n"
            "atexit._run_exitfuncs()\n"
            "print(xb._default_backend is not None); os._exit(0)")  # fmt: skip
    kept = [subprocess.run([sys.executable, "-c", code, arg], capture_output=True, text=True,
                           check=True).stdout.strip() for arg in ("skip", "keep")]  # fmt: skip
    assert kept == ["True", "False"]
