"""SIGKILL at random moments, then the project's own `hafc sweep ... --resume`, bitwise equal to
an uninterrupted run; a live second writer is refused (docs/hdf5.md, "Crash safety and resume").

The runs are the real closed loop on the shipped linear plant (configs/linear_damaged_wing.toml)
with NASA's synthetic model (no trim) on a 0.3 s horizon, as subprocesses of `hafc sweep` that
share one JAX compilation cache, so a process costs its start-up (~2-3 s) and little else.

Kill moments (a seeded RNG draws them):
- before the results file exists (start-up, plant build, trace: "before the first chunk");
- at a random time after it appeared (between chunks or inside one);
- inside a chunk write, exactly: the same command with h5py's dataset writes wrapped so that the
  process SIGKILLs itself at the k-th write (among the data rows, between the rows and the
  done mask, or in the done-mask write).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("hafc_jax.closed_loop")

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
N_GAMMA = 40
SPEC = f"""
name = "kill"
base = "{LINEAR}"
[overrides]
linear_model = "nasa_synthetic"
duration_s = 0.3
save_every = 1
direct = true
[grid]
gamma = {{linspace = [0.0, 2000.0, {N_GAMMA}]}}
mu = [0.0, 1.0]
"""
N = 2 * N_GAMMA
BATCH = "2"
# The `hafc` command, run by this interpreter (the console script may not be on PATH).
HAFC = [sys.executable, "-c", "import sys; from hafc_jax.cli.main import main; sys.exit(main())"]
# The same command, SIGKILLing itself at the K-th h5py dataset write (K from the environment).
HAFC_SELF_KILL = [
    sys.executable,
    "-c",
    "import os, signal, sys, h5py\n"
    "k = int(os.environ['KILL_AT_WRITE']); n = [0]\n"
    "orig = h5py.Dataset.__setitem__\n"
    "def setitem(self, key, value):\n"
    "    n[0] += 1\n"
    "    if n[0] == k: os.kill(os.getpid(), signal.SIGKILL)\n"
    "    orig(self, key, value)\n"
    "h5py.Dataset.__setitem__ = setitem\n"
    "from hafc_jax.cli.main import main; sys.exit(main())",
]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("kill")
    spec = d / "kill.toml"
    spec.write_text(SPEC)
    env = {
        **os.environ,
        "JAX_PLATFORMS": "cpu",
        "JAX_COMPILATION_CACHE_DIR": str(d / "jax_cache"),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
    }
    ref = d / "ref.h5"
    argv = ["sweep", str(spec), "-o", str(ref), "--batch-size", BATCH, "--no-progress"]
    t0 = time.perf_counter()
    p = subprocess.Popen([*HAFC, *argv], env=env, stderr=subprocess.PIPE, text=True)
    appeared = None
    while p.poll() is None:
        if appeared is None and ref.exists():
            appeared = time.perf_counter() - t0
        time.sleep(0.005)
    total = time.perf_counter() - t0
    assert p.returncode == 0, p.stderr.read()
    appeared = appeared if appeared is not None else 0.8 * total
    # the reference run compiled into the cache: later processes start faster than it did
    return {"dir": d, "spec": spec, "ref": ref, "env": env, "appeared": 0.6 * appeared}


def numeric_datasets(path: Path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda n, o: (
                out.__setitem__(n, o[...])
                if isinstance(o, h5py.Dataset) and o.dtype.kind in "fiub"
                else None
            )
        )
    return out


def assert_bitwise_equal(path: Path, ref: Path) -> None:
    a, b = numeric_datasets(path), numeric_datasets(ref)
    assert sorted(a) == sorted(b)
    for k in b:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), f"dataset {k} differs"


def state_after_kill(path: Path) -> str:
    """What the killed writer left on disk."""
    partial = path.with_name(path.name + ".partial")
    if not path.exists():
        return "no file yet" + (" (a .partial)" if partial.exists() else "")
    with h5py.File(path, "r", swmr=True) as f:
        done = f["done"][...]
        written = np.isfinite(f["param_gamma_q"][...])
    if (written & (done == 0)).any():
        return f"rows written but not marked done, {int(done.sum())}/{N} done"
    return f"{int(done.sum())}/{N} done"


def assert_done_rows_final(path: Path, ref: Path) -> int:
    """Every row marked done is bitwise the reference's (nothing half-written is marked)."""
    with h5py.File(path, "r", swmr=True) as f, h5py.File(ref, "r") as g:
        done = f["done"][...] == 1
        for k in g:
            if g[k].shape[:1] == (N,) and g[k].dtype.kind in "fiu" and k != "done":
                assert f[k][...][done].tobytes() == g[k][...][done].tobytes(), k
    return int(done.sum())


def kill_once(setup, out: Path, kind: str, when: float, resume: bool) -> tuple[str, str]:
    """Run `hafc sweep` (a resume if ``resume``) on ``out`` and SIGKILL it: ``before`` at
    ``when`` s after start, ``after`` at ``when`` s after the file (re)appeared or was reopened,
    ``write`` at the ``when``-th h5py dataset write. Returns (moment, what the file holds)."""
    env = dict(setup["env"])
    argv = ["sweep", str(setup["spec"]), "-o", str(out), "--batch-size", BATCH, "--no-progress"]
    argv += ["--resume"] if resume else []
    if kind == "write":
        env["KILL_AT_WRITE"] = str(int(when))
        p = subprocess.run([*HAFC_SELF_KILL, *argv], env=env, capture_output=True, timeout=120)
        if p.returncode == 0:
            return f"write {int(when)}: finished first", state_after_kill(out)
        assert p.returncode == -signal.SIGKILL, p.stderr.decode()[-2000:]
        return f"inside a chunk write (h5py write {int(when)})", state_after_kill(out)
    p = subprocess.Popen([*HAFC, *argv], env=env, stderr=subprocess.DEVNULL)
    t0 = time.perf_counter()
    if kind == "after":  # from the moment the writer holds the file (its lock file exists)
        lock = Path(str(out) + ".lock")
        while not lock.exists() and p.poll() is None and time.perf_counter() - t0 < 60:
            time.sleep(0.002)
        t0 = time.perf_counter()
    while time.perf_counter() - t0 < when and p.poll() is None:
        time.sleep(0.002)
    p.send_signal(signal.SIGKILL)
    p.wait()
    moment = f"{kind} {when:.2f} s" + (": finished first" if p.returncode == 0 else "")
    return moment, state_after_kill(out)


def resume_to_the_end(setup, out: Path) -> str:
    argv = ["sweep", str(setup["spec"]), "-o", str(out), "--batch-size", BATCH, "--no-progress"]
    r = subprocess.run([*HAFC, *argv, "--resume"], env=setup["env"], capture_output=True,
                       text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert_bitwise_equal(out, setup["ref"])
    for suffix in (".lock", ".partial"):
        assert not Path(str(out) + suffix).exists()
    return r.stderr


def independent_trial(setup, k: int, kind: str, when: float) -> list[str]:
    """One kill of a fresh sweep, then `hafc sweep --resume` to the end."""
    out = setup["dir"] / f"t{k}.h5"
    moment, state = kill_once(setup, out, kind, when, resume=False)
    err = resume_to_the_end(setup, out)
    if out.exists() and "finished first" not in moment and state != "no file yet":
        assert "was left open by a writer that was killed" in err, err
    return [f"trial {k}: killed {moment} -> {state}; resumed, bitwise equal"]


def chained_trials(setup, moments) -> list[str]:
    """Kill after kill on one file: every process after the first is a `--resume` that recovers
    the previous killed writer's file and is killed in turn; after each kill every done row is
    bitwise final and no done row is lost. Before one of the resumes the lock file is deleted
    (a file copied without it). The last resume runs to the end: bitwise equal."""
    out = setup["dir"] / "chain.h5"
    lines, n_done = [], 0
    for j, (kind, when) in enumerate(moments):
        if j == len(moments) // 2:
            Path(str(out) + ".lock").unlink(missing_ok=True)
        moment, state = kill_once(setup, out, kind, when, resume=j > 0)
        now = assert_done_rows_final(out, setup["ref"]) if out.exists() else 0
        assert now >= n_done, (moment, state)
        n_done = now
        lines.append(f"chain {j}: killed {moment} -> {state}")
    resume_to_the_end(setup, out)
    lines.append("chain: resumed to the end, bitwise equal")
    return lines


def test_sigkill_at_random_moments_then_resume_is_bitwise_equal(setup, record_property):
    rng = np.random.default_rng(20240608)
    appeared = setup["appeared"]
    # h5py writes of a chunk: params (10), indices (2), metrics (16), histories (8), the time
    # scale (first chunk only), then the done mask: 38 in the first chunk, 37 in the others.
    # Kills land mid-rows (before the flush), after the rows' flush (write 38: the done
    # mask of chunk 1) and mid-rows of later chunks.
    independent = [
        ("before", float(rng.uniform(0.2, 1.0) * appeared)),
        ("write", 38.0),
        ("write", float(38 + 37 * int(rng.integers(1, 5)) + int(rng.integers(5, 30)))),
    ]
    # "after": within a second of the writer taking the file (build, trace, first chunks)
    chain = [
        ("before", float(rng.uniform(0.2, 1.0) * appeared)),
        ("write", float(rng.integers(2, 37))),
        ("after", float(rng.uniform(0.05, 1.0))),
        ("write", float(37 * int(rng.integers(1, 4)))),  # a done-mask write
        ("before", float(rng.uniform(0.5, 1.0) * appeared)),
        ("write", float(37 * int(rng.integers(2, 5)) + int(rng.integers(1, 36)))),
        ("after", float(rng.uniform(0.05, 1.0))),
        ("write", float(rng.integers(40, 150))),
    ]
    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = [pool.submit(chained_trials, setup, chain)]
        jobs += [pool.submit(independent_trial, setup, k, *m) for k, m in enumerate(independent)]
        report = [line for j in jobs for line in j.result()]
    record_property("sigkill_trials", "; ".join(report))
    print("\n".join(report))
    kills = [r for r in report if "killed" in r and "finished first" not in r]
    assert len(kills) >= 10, "\n".join(report)
    assert sum("before" in r and "no file yet" in r for r in report) >= 1, report
    assert sum("inside a chunk write" in r for r in report) >= 5, report


def test_a_live_writer_is_refused_even_with_overwrite(setup, capsys):
    """A stopped (SIGSTOP) writer is alive: a second `hafc sweep` with --overwrite or --resume
    is refused with one line and exit 2 and the file is untouched; `hafc inspect` names the
    running writer; the first writer then finishes, bitwise equal to the uninterrupted run."""
    from hafc_jax.cli.main import main

    d, env = setup["dir"], setup["env"]
    out = d / "live.h5"
    argv = ["sweep", str(setup["spec"]), "-o", str(out), "--batch-size", BATCH, "--no-progress"]
    a = subprocess.Popen([*HAFC, *argv], env=env, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.perf_counter()
        while not Path(str(out) + ".lock").exists() or not out.exists():
            assert a.poll() is None and time.perf_counter() - t0 < 60
            time.sleep(0.002)
        a.send_signal(signal.SIGSTOP)
        before = out.stat()
        for extra in (["--overwrite"], ["--resume"]):
            b = subprocess.run([*HAFC, *argv, *extra], env=env, capture_output=True, text=True)
            err = b.stderr.strip()
            assert b.returncode == 2 and "\n" not in err, err
            assert "being written by a running sweep" in err and f"pid {a.pid}" in err, err
        assert main([*argv, "--overwrite"]) == 2  # in this process too, before any build
        assert "being written by a running sweep" in capsys.readouterr().err
        after = out.stat()
        assert (after.st_ino, after.st_size, after.st_mtime_ns) == (
            before.st_ino,
            before.st_size,
            before.st_mtime_ns,
        )
        assert main(["inspect", str(out)]) == 0
        assert f"writer: running (pid {a.pid}" in capsys.readouterr().out
    finally:
        a.send_signal(signal.SIGCONT)
    assert a.wait(timeout=120) == 0, a.stderr.read()
    assert_bitwise_equal(out, setup["ref"])
    assert not Path(str(out) + ".lock").exists()
