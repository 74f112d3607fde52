"""Bad inputs never run and never blow up memory; damaged files are refused; every CLI error is
one line and exit 2 (issue 8). Sweeps here run on the TEST-ONLY FAKE closed loop
(tests/test_sweep_fake.py) through the real `hafc` CLI code, except where a case needs the real
config loader (then nothing is simulated)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from test_sweep_fake import FakeConfig, fake_default_params, fake_simulate_batch, run_fake_sweep

from hafc_jax.cli.main import main
from hafc_jax.io import Results, ResultsFileError
from hafc_jax.io.superblock import lookup3, read_superblock
from hafc_jax.sweep import SpecError
from hafc_jax.sweep.budget import check_simulation, parse_size

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
HAFC = [sys.executable, "-c", "import sys; from hafc_jax.cli.main import main; sys.exit(main())"]
OK_SPEC = 'name = "ok"\nbase = "fake.toml"\n[grid]\ngamma = [0.0, 10.0, 100.0]\nmu = [0.0, 1.0]\n'


@pytest.fixture
def fake_backend(monkeypatch):
    """`hafc sweep` with the fake closed loop; records whether the plant 'build' ran."""
    import hafc_jax.sweep.backend as backend

    built = []

    def closed_loop_backend(spec, spec_path=None):
        try:
            cfg = FakeConfig(**dict(spec.overrides))
        except (ValidationError, TypeError) as exc:
            raise SpecError(f"config: {' '.join(str(exc).split())[:200]}") from None
        return cfg, fake_default_params(), fake_simulate_batch, Path("fake.toml")

    monkeypatch.setattr(backend, "closed_loop_backend", closed_loop_backend)
    monkeypatch.setattr(backend, "prepare", lambda config: lambda: built.append(1))
    return built


def files_in(d: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in d.rglob("*")
        if p.is_file()
    }


def refused(capsys, argv, needle, d: Path | None = None):
    """exit 2, one line on stderr containing ``needle``, nothing under ``d`` touched."""
    before = files_in(d) if d else None
    code = main(argv)
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert code == 2, (code, err, cap.out)
    assert err and "\n" not in err, err
    assert needle in err, err
    if d is not None:
        assert files_in(d) == before
    return err


# --- `hafc sweep` on bad specs and options (the fake closed loop) --------------------------------

SPECS = {  # name: (spec text, needle)
    "unknown axis": ('name="b"\nbase="x"\n[grid]\ngama=[1.0]\n', "unknown grid axis 'gama'"),
    "empty file": ("", "missing required key 'name'"),
    "bad toml": ("name = \n", "invalid TOML"),
    "string value": ('name="b"\nbase="x"\n[grid]\ngamma=["a"]\n', "expected a number"),
    "nan value": ('name="b"\nbase="x"\n[grid]\ngamma=[nan]\n', "not finite"),
    "inf value": ('name="b"\nbase="x"\n[grid]\ngamma=[inf]\n', "not finite"),
    "negative gamma": ('name="b"\nbase="x"\n[grid]\ngamma=[-1.0]\n', "must be >= 0"),
    "negative delay": ('name="b"\nbase="x"\n[grid]\ndelay_s=[-0.1]\n', "must be >= 0"),
    "logspace n=0": ('name="b"\nbase="x"\n[grid]\ngamma={logspace=[0,1,0]}\n', "integer >= 1"),
    "logspace n=1.5": ('name="b"\nbase="x"\n[grid]\ngamma={logspace=[0,1,1.5]}\n', "integer >= 1"),
    "linspace pair": ('name="b"\nbase="x"\n[grid]\ngamma={linspace=[0,1]}\n', "takes [start"),
    "logspace overflow": (
        'name="b"\nbase="x"\n[grid]\ngamma={logspace=[1,400,3]}\n',
        "values must be finite",  # the rule of hafc_jax.parameters, checked at parse time
    ),
    "both generators": (
        'name="b"\nbase="x"\n[grid]\ngamma={logspace=[0,1,2],linspace=[0,1,2]}\n',
        "exactly one of",
    ),
    "zip lengths": (
        'name="b"\nbase="x"\nzip=[["gamma","mu"]]\n[grid]\ngamma=[1.0,2.0]\nmu=[1.0]\n',
        "same length",
    ),
    "zip unknown": (
        'name="b"\nbase="x"\nzip=[["gamma","nu"]]\n[grid]\ngamma=[1.0]\n',
        "not a [grid] axis",
    ),
    "zip single": ('name="b"\nbase="x"\nzip=[["gamma"]]\n[grid]\ngamma=[1.0]\n', "at least two"),
    "duplicates": ('name="b"\nbase="x"\n[grid]\ngamma=[1.0,1.0]\n', "duplicate values"),
    "unknown key": ('name="b"\nbase="x"\nfoo=1\n[grid]\ngamma=[1.0]\n', "unknown key(s)"),
    "stride 0": (
        'name="b"\nbase="x"\n[grid]\ngamma=[1.0]\n[output]\nhistory_stride=0\n',
        "history_stride must be >= 1",
    ),
    "stride text": (
        'name="b"\nbase="x"\n[grid]\ngamma=[1.0]\n[output]\nhistory_stride="x"\n',
        "history_stride",
    ),
    "damage case 7": ('name="b"\nbase="x"\n[grid]\ndamage_case=[7]\n', "0 (undamaged) to 6"),
    "damage case 1.5": ('name="b"\nbase="x"\n[grid]\ndamage_case=[1.5]\n', "must be integers"),
    "seed 0.5": ('name="b"\nbase="x"\n[grid]\nseed=[0.5]\n', "must be integers"),
    "seed beyond int32": ('name="b"\nbase="x"\n[grid]\nseed=[3000000000]\n', "32-bit integer"),
    "name not string": ('name=5\nbase="x"\n[grid]\ngamma=[1.0]\n', "'name' must be"),
    "empty base": ('name="b"\nbase=""\n[grid]\ngamma=[1.0]\n', "'base' must be"),
    "empty grid": ('name="b"\nbase="x"\n[grid]\n', "empty [grid]"),
    "figure kind": (
        'name="b"\nbase="x"\n[grid]\ngamma=[1.0]\n[[figure]]\nkind="pie"\nfile="a.png"\n',
        "figure[0].kind",
    ),
    "overrides not table": ('name="b"\nbase="x"\noverrides=3\n[grid]\ngamma=[1.0]\n', "table"),
    "huge linspace": (  # refused before the spec parser would allocate 8e12 bytes
        'name="b"\nbase="x"\n[grid]\ngamma={linspace=[0,1,1000000000000]}\n',
        "more than the memory cap holds",
    ),
    "1e9 grid": (  # the case: 1e9 combinations
        'name="b"\nbase="x"\n[grid]\ngamma={linspace=[0,1,100000]}\nmu={linspace=[0,1,10000]}\n',
        "bookkeeping alone needs",
    ),
    "fake config rejects": (
        'name="b"\nbase="x"\n[overrides]\nn_time="many"\n[grid]\ngamma=[1.0]\n',
        "config:",
    ),
}


@pytest.mark.parametrize("case", sorted(SPECS))
def test_bad_spec_is_refused_and_nothing_is_touched(case, tmp_path, capsys, fake_backend):
    text, needle = SPECS[case]
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    out = tmp_path / "out" / "r.h5"
    refused(capsys, ["sweep", str(spec), "-o", str(out), "--no-progress"], needle, tmp_path)
    assert not fake_backend  # nothing was built
    assert not (tmp_path / "out").exists()


OPTIONS = {  # name: (extra argv, needle)
    "memory cap text": (["--memory-cap", "lots"], "--memory-cap must be a size"),
    "memory cap zero": (["--memory-cap", "0"], "must be a positive size"),
    "memory cap negative": (["--memory-cap=-5GB"], "--memory-cap must be a size"),
    "memory cap unit": (["--memory-cap", "5 parsecs"], "--memory-cap must be a size"),
    "memory cap tiny": (["--memory-cap", "10B"], "bookkeeping alone needs"),
    "memory cap chunk": (["--memory-cap", "2KiB"], "over the memory cap"),
    "file cap tiny": (["--max-file-size", "1KB"], "over the file cap"),
    "file cap text": (["--max-file-size", "x"], "--max-file-size must be a size"),
    "batch negative": (["--batch-size", "-3"], "--batch-size must be a positive"),
    "batch float": (["--batch-size", "1.5"], "--batch-size must be a positive"),
    "batch zero": (["--batch-size", "0"], "--batch-size must be a positive"),
    "resume and overwrite": (["--resume", "--overwrite"], "exclude each other"),
    "set without =": (["--set", "novalue"], "--set expects KEY=VALUE"),
}


@pytest.mark.parametrize("case", sorted(OPTIONS))
def test_bad_option_is_refused(case, tmp_path, capsys, fake_backend):
    extra, needle = OPTIONS[case]
    spec = tmp_path / "s.toml"
    spec.write_text(OK_SPEC)
    argv = ["sweep", str(spec), "-o", str(tmp_path / "r.h5"), "--no-progress", *extra]
    refused(capsys, argv, needle, tmp_path)
    assert not (tmp_path / "r.h5").exists()


def test_bad_paths_are_refused_before_the_build(tmp_path, capsys, fake_backend):
    spec = tmp_path / "s.toml"
    spec.write_text(OK_SPEC)
    (tmp_path / "plain").write_text("")
    (tmp_path / "adir").mkdir()
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "specdir.toml").mkdir()
    cases = [
        (["-o", str(tmp_path / "plain" / "r.h5")], "is a file, not a directory"),  # issue
        (["-o", str(tmp_path / "plain" / "deeper" / "r.h5")], "is a file, not a directory"),
        (["-o", str(tmp_path / "adir"), "--overwrite"], "is a directory"),
        (["-o", str(tmp_path / "adir"), "--resume"], "is a directory"),
    ]
    for extra, needle in cases:
        refused(capsys, ["sweep", str(spec), "--no-progress", *extra], needle, tmp_path)
    for bad, needle in (("binary.toml", "not a text (UTF-8)"), ("specdir.toml", "not found")):
        argv = ["sweep", str(tmp_path / bad), "-o", str(tmp_path / "r.h5")]
        refused(capsys, argv, needle, tmp_path)
    assert not fake_backend  # all refused before the plant build


def test_batch_larger_than_the_grid_is_clamped(tmp_path, capsys, fake_backend):
    """The issue's `--batch-size 1000000000` on a two-combination grid: runs as one chunk of 2."""
    spec = tmp_path / "s.toml"
    spec.write_text('name = "two"\nbase = "x"\n[grid]\ngamma = [0.0, 1.0]\n')
    argv = ["sweep", str(spec), "-o", str(tmp_path / "r.h5"), "--batch-size", "1000000000"]
    assert main([*argv, "--no-progress"]) == 0
    assert "batch 2," in capsys.readouterr().out
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert f["done"][...].all() and int(f.attrs["batch_size"]) == 2


def test_sizes_and_the_simulation_cap():
    assert parse_size("512MiB") == 512 * 1024**2 and parse_size("2GB") == 2 * 10**9
    assert parse_size("4e9") == 4 * 10**9 and parse_size(1024) == 1024
    for bad in ("", "1 XB", "nan", "inf", "-1", True):
        with pytest.raises(SpecError):
            parse_size(bad)

    class Horizon:
        def __init__(self, duration_s, dt=0.01, save_every=5):
            self.duration_s, self.dt, self.save_every = duration_s, dt, save_every

    # the issue's `simulate --set duration_s=1e7`: 2e8 samples, refused at a 2 GiB cap
    with pytest.raises(SpecError, match="over the memory cap"):
        check_simulation(Horizon(1e7), 2 * 1024**3)
    assert 0 < check_simulation(Horizon(20.0), 2 * 1024**3) < 2 * 1024**2
    for duration, dt in ((float("inf"), 0.01), (float("nan"), 0.01), (-1.0, 0.01), (1.0, 0.0)):
        with pytest.raises(SpecError, match="finite positive"):
            check_simulation(Horizon(duration, dt), 2 * 1024**3)


# --- the real config loader: nothing is simulated -----------------------------------------------


@pytest.mark.parametrize(
    ("sets", "needle"),
    [
        (["duration_s=inf"], "duration_s"),  # the infinite duration
        (["duration_s=1e7"], "over the memory cap"),
        (["dt=nan"], "dt"),
    ],
)
def test_real_config_horizons_are_refused(tmp_path, capsys, sets, needle):
    pytest.importorskip("hafc_jax.closed_loop")
    spec = tmp_path / "s.toml"
    spec.write_text(f'name = "h"\nbase = "{LINEAR}"\n[grid]\ngamma = [0.0]\n')
    argv = ["sweep", str(spec), "-o", str(tmp_path / "r.h5"), "--memory-cap", "1GiB"]
    for s in sets:
        argv += ["--set", s]
    refused(capsys, argv, needle, tmp_path)


def test_binary_config_is_one_line(tmp_path, capsys):
    pytest.importorskip("hafc_jax.closed_loop")
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    spec = tmp_path / "s.toml"
    spec.write_text(f'name = "c"\nbase = "{cfg}"\n[grid]\ngamma = [0.0]\n')
    refused(capsys, ["sweep", str(spec), "-o", str(tmp_path / "r.h5")], "c.toml", tmp_path)


# --- hypothesis: whatever spec is generated runs or is refused, touching nothing ---------------

AXES = ["gamma", "mu", "lam", "r", "eta", "delay_s", "seed", "damage_case", "nu", "Gamma"]
NUMBERS = st.one_of(
    st.integers(-3, 3),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, 1.0, 1e3, 1e300, -0.0]),
)
VALUE = st.one_of(
    NUMBERS,
    st.lists(NUMBERS, min_size=0, max_size=4),
    st.builds(
        lambda k, a, b, n: {k: [a, b, n]},
        st.sampled_from(["linspace", "logspace", "geomspace"]),
        NUMBERS,
        NUMBERS,
        st.one_of(st.integers(-1, 4), st.floats(0, 3)),
    ),
    st.text(max_size=3),
    st.booleans(),
)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if v != v:
            return "nan"
        if v in (float("inf"), float("-inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"


SPEC_PARTS = st.fixed_dictionaries(
    {
        "grid": st.dictionaries(st.sampled_from(AXES), VALUE, max_size=3),
        "zip": st.one_of(
            st.none(), st.lists(st.lists(st.sampled_from(AXES), max_size=3), min_size=1, max_size=2)
        ),
        "overrides": st.dictionaries(
            st.sampled_from(["n_time", "dt", "n_weights"]),
            st.one_of(st.integers(-2, 20), st.floats(allow_nan=True), st.text(max_size=2)),
            max_size=2,
        ),
        "stride": st.one_of(st.none(), st.integers(-1, 5)),
        "batch": st.one_of(st.none(), st.integers(-1, 10**9)),
    }
)


def fake_closed_loop_backend(spec, spec_path=None):
    """The sweep backend on the fake closed loop (tests/test_sweep_fake.py), its config from the
    spec's overrides, refused in one line as a real config would be."""
    try:
        cfg = FakeConfig(**dict(spec.overrides))
    except (ValidationError, TypeError) as exc:
        raise SpecError(f"config: {' '.join(str(exc).split())[:200]}") from None
    # the fake's sizes are bounded like a real config's (pydantic coerces an integral float
    # such as 1e16 to an int, and the fake traces one op per weight)
    if not (1 <= cfg.n_time <= 50 and 1 <= cfg.n_weights <= 50 and cfg.dt > 0):
        raise SpecError("config: n_time, n_weights, dt out of range")
    return cfg, fake_default_params(), fake_simulate_batch, Path("fake.toml")


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(parts=SPEC_PARTS)
def test_generated_specs_run_or_are_refused_cleanly(parts, tmp_path_factory, capsys, monkeypatch):
    import hafc_jax.sweep.backend as backend

    monkeypatch.setattr(backend, "closed_loop_backend", fake_closed_loop_backend)
    monkeypatch.setattr(backend, "prepare", lambda config: lambda: None)
    d = tmp_path_factory.mktemp("hyp")
    lines = ['name = "h"', 'base = "x"']
    if parts["zip"] is not None:
        lines.append(f"zip = {toml_value(parts['zip'])}")
    lines.append("[overrides]")
    lines += [f"{k} = {toml_value(v)}" for k, v in parts["overrides"].items()]
    lines.append("[grid]")
    lines += [f"{k} = {toml_value(v)}" for k, v in parts["grid"].items()]
    if parts["stride"] is not None:
        lines += ["[output]", f"history_stride = {parts['stride']}"]
    spec = d / "s.toml"
    spec.write_text("\n".join(lines) + "\n")
    out = d / "o" / "r.h5"
    argv = ["sweep", str(spec), "-o", str(out), "--no-progress", "--memory-cap", "256MiB"]
    if parts["batch"] is not None:
        argv += ["--batch-size", str(parts["batch"])]
    code = main(argv)
    cap = capsys.readouterr()
    assert code in (0, 2), (code, cap.err)
    if code == 2:
        err = cap.err.strip()
        assert err.startswith("hafc sweep: error: ") and "\n" not in err, err
        assert not (d / "o").exists()  # no file, no .partial, no lock
    else:
        assert sorted(p.name for p in (d / "o").iterdir()) == ["r.h5"]
        with Results(out) as res:
            assert res.done.all()


# --- damaged results files: refused with one line, never a hang ----------------------------------

GOOD_SPEC = 'name = "d"\nbase = "x"\n[grid]\ngamma = {linspace = [0, 1000, 40]}\nmu = [0.0, 1.0]\n'


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "good.h5"
    run_fake_sweep(path, GOOD_SPEC, batch_size=8)
    return path


def cut(src: Path, dst: Path, frac: float) -> Path:
    shutil.copy(src, dst)
    os.truncate(dst, int(src.stat().st_size * frac))
    return dst


def edit(src: Path, dst: Path, fn) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        fn(f)
    return dst


def _set(f, name, value):
    f[name][...] = value


def _patch_superblock(path: Path, flags: int | None = None, checksum_ok: bool = True) -> Path:
    head = bytearray(path.read_bytes()[:48])
    if flags is not None:
        head[11] = flags
    head[44:48] = (lookup3(bytes(head[:44])) ^ (0 if checksum_ok else 1)).to_bytes(4, "little")
    with open(path, "r+b") as fh:
        fh.write(head)
    return path


DAMAGE = {  # name: (make(good, dst), needle)
    "cut to half": (lambda g, p: cut(g, p, 0.5), "is truncated"),
    "cut to 90%": (lambda g, p: cut(g, p, 0.9), "is truncated"),
    "cut to 99%": (lambda g, p: cut(g, p, 0.99), "is truncated"),
    "cut to 10%": (lambda g, p: cut(g, p, 0.1), "is truncated"),
    "cut to 20 bytes": (lambda g, p: cut(g, p, 20 / g.stat().st_size), "cut short"),
    "empty file": (lambda g, p: cut(g, p, 0.0), "no HDF5 signature"),
    "text file": (lambda g, p: (p.write_text("not hdf5"), p)[1], "no HDF5 signature"),
    "bad superblock checksum": (
        lambda g, p: _patch_superblock(Path(shutil.copy(g, p)), checksum_ok=False),
        "fails its checksum",
    ),
    "no grid_json": (
        lambda g, p: edit(g, p, lambda f: f.attrs.__delitem__("grid_json")),
        "'grid_json' is missing",
    ),
    "no spec_hash": (
        lambda g, p: edit(g, p, lambda f: f.attrs.__delitem__("spec_hash")),
        "'spec_hash' is missing",
    ),
    "bad grid_json": (
        lambda g, p: edit(g, p, lambda f: f.attrs.__setitem__("grid_json", "{oops")),
        "is not a grid",
    ),
    "grid_shape mismatch": (
        lambda g, p: edit(g, p, lambda f: f.attrs.__setitem__("grid_shape", np.array([3, 3]))),
        "disagrees with grid_json",
    ),
    "no done": (lambda g, p: edit(g, p, lambda f: f.__delitem__("done")), "'done' is missing"),
    "no status": (
        lambda g, p: edit(g, p, lambda f: f.__delitem__("status")),
        "'status' is missing",
    ),
    "no param": (
        lambda g, p: edit(g, p, lambda f: f.__delitem__("param_gamma")),
        "'param_gamma' is missing",
    ),
    "done 7": (lambda g, p: edit(g, p, lambda f: _set(f, "done", 7)), "other than 0 and 1"),
    "done without status": (
        lambda g, p: edit(g, p, lambda f: _set(f, "status", -1)),
        "marked done but hold no result",
    ),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
@pytest.mark.parametrize("command", ["inspect", "plot", "analyze"])
def test_damaged_file_is_refused_by_every_reader(case, command, good, tmp_path, capsys):
    make, needle = DAMAGE[case]
    path = make(good, tmp_path / "bad.h5")
    argv = [command, str(path)] + (["-o", str(tmp_path / "f.png")] if command == "plot" else [])
    refused(capsys, argv, needle)
    assert not (tmp_path / "f.png").exists()


def test_resume_of_a_damaged_file_is_refused_untouched(good, tmp_path, capsys, fake_backend):
    spec = tmp_path / "s.toml"
    spec.write_text(GOOD_SPEC)
    for frac in (0.5, 0.9):
        path = cut(good, tmp_path / f"c{frac}.h5", frac)
        argv = ["sweep", str(spec), "-o", str(path), "--resume", "--no-progress"]
        refused(capsys, argv, "is truncated", tmp_path)


def test_readers_never_hang_on_a_half_file(good, tmp_path):
    """The hang of the issue: libhdf5's SWMR reader retries the damaged metadata of a cut file
    for minutes. `hafc inspect` / `plot` / `analyze` answer at once (timeout 60 s each)."""
    big = tmp_path / "big.h5"
    run_fake_sweep(big, GOOD_SPEC.replace("40]", "400]"), batch_size=50)
    half = cut(big, tmp_path / "half.h5", 0.5)
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    procs = [
        subprocess.Popen([*HAFC, c, str(half)], env=env, stderr=subprocess.PIPE, text=True)
        for c in ("inspect", "plot", "analyze")
    ]
    for p in procs:
        _, err = p.communicate(timeout=60)
        assert p.returncode == 2 and "is truncated" in err and err.count("\n") == 1, err


def test_a_killed_writers_file_is_read_with_a_hint(good, tmp_path, capsys):
    """Flags of a dead writer (as SIGKILL leaves them): readers work and say how to finish it."""
    path = _patch_superblock(Path(shutil.copy(good, tmp_path / "k.h5")), flags=5)
    assert read_superblock(path).open_for_writing
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "writer: interrupted" in out and "--resume" in out
    from hafc_jax.io.analysis_store import write_analysis

    with pytest.raises(ResultsFileError, match="left open by a sweep that was killed"):
        write_analysis(path, np.arange(2), {"x": np.zeros(2)}, {}, {})


def test_rows_of_an_interrupted_chunk_are_not_an_error(tmp_path):
    """Rows written but not marked done (a crash between the two flushes) are legitimate."""
    path = tmp_path / "p.h5"
    run_fake_sweep(path, GOOD_SPEC, batch_size=8)
    with h5py.File(path, "r+") as f:
        f["done"][5:10] = 0
    with Results(path) as res:
        assert int(res.done.sum()) == 75
    with pytest.raises(ResultsFileError, match="combination numbers must be in"):
        with Results(path) as res:
            res.history("omega", [80])


def test_broken_pipe_exits_quietly(good):
    """`hafc inspect f.h5 | head -1`: no traceback, no message, exit 141 (128 + SIGPIPE)."""
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    p = subprocess.Popen([*HAFC, "inspect", str(good)], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)  # fmt: skip
    p.stdout.close()  # hang up before it prints, as `head` does after its lines
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141 and err == "", err


PEAK_RSS = (
    "import resource, subprocess, sys\n"
    "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
    "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    "print(p.stderr.strip())\n"
)


def test_a_1e9_grid_never_grows_the_process(tmp_path):
    """The issue's 1e9-combination grid passed 3 GiB of RSS in 12 s: now it is refused before
    anything of its size exists, at the start-up RSS of a refused command (measured peak RSS of
    the `hafc sweep` process, against one refused for a bad --set)."""
    spec = tmp_path / "big.toml"
    spec.write_text(
        f'name = "big"\nbase = "{LINEAR}"\n[grid]\ngamma = {{linspace = [0, 1, 100000]}}\n'
        "mu = {linspace = [0, 1, 10000]}\n"
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    peaks = {}
    for name, extra in (("bad set", ["--set", "novalue"]), ("1e9 grid", [])):
        argv = [*HAFC, "sweep", str(spec), "-o", str(tmp_path / "o" / "big.h5"), *extra]
        p = subprocess.run([sys.executable, "-c", PEAK_RSS, *argv], env=env, capture_output=True,
                           text=True, timeout=120)  # fmt: skip
        code, rss_kb = p.stdout.split("\n")[0].split()
        err = p.stdout.split("\n", 1)[1].strip()
        assert code == "2" and "\n" not in err, p.stdout
        peaks[name] = int(rss_kb) / 1024
    assert "bookkeeping alone needs" in err
    assert not (tmp_path / "o").exists()
    print(f"peak RSS MiB: {peaks}")
    assert peaks["1e9 grid"] < peaks["bad set"] + 64, peaks
