"""Issue 18: every file the CLI reads (sim config, sweep spec, tune spec, results file, tune
file) with bad content (binary, not UTF-8, nested too deeply, a directory, a device, HDF5 but
not ours, damaged fields) is one line and exit 2, with nothing left behind; an output folder
that cannot be made is named; the analysis refuses float32 as ``simulate`` does. Nothing here
simulates: every case is refused before a run."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import test_reliability_inputs as inputs
from test_reliability_inputs import OK_SPEC, refused
from test_sweep_fake import run_fake_sweep

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256))
DEEP = "v = " + "[" * 3000 + "]" * 3000 + "\n"  # tomllib recursed past Python's limit
fake_backend = inputs.fake_backend  # the fixture, shared
TUNE_SPEC = f"""name = "t"
base = "{LINEAR}"
[tune]
steps = 1
check_iterations = 0
[tune.parameters]
gamma = {{bounds = [10.0, 1e4], coords = "log", start = [100.0]}}
"""
BAD_TEXT = {  # name: (bytes, needle)
    "random bytes": (bytes([0x9A, 0xFF, 0x00, 0xC3]) * 64, "not a text (UTF-8) TOML file"),
    "png": (PNG, "not a text (UTF-8) TOML file"),
    "latin-1": ('name = "caf\xe9"\n'.encode("latin-1"), "not a text (UTF-8) TOML file"),
    "nested too deeply": (DEEP.encode(), "nested too deeply"),
    "nul bytes": (b"name = \x00\x00\n", "TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_TEXT))
def test_simulate_bad_config_is_one_line(case, tmp_path, capsys):
    """Fault (a): `hafc simulate BINARY` printed a UnicodeDecodeError traceback, exit 1."""
    data, needle = BAD_TEXT[case]
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(data)
    err = refused(capsys, ["simulate", str(cfg)], needle, tmp_path)
    assert str(cfg) in err


def test_simulate_config_that_is_a_directory(tmp_path, capsys):
    (tmp_path / "d.toml").mkdir()
    refused(capsys, ["simulate", str(tmp_path / "d.toml")], "not a regular file", tmp_path)


def test_a_config_that_never_ends_is_refused(tmp_path, capsys):
    """A sweep spec whose base is /dev/zero: refused at once, not read forever."""
    spec = tmp_path / "s.toml"
    spec.write_text('name = "z"\nbase = "/dev/zero"\n[grid]\ngamma = [0.0]\n')
    refused(capsys, ["sweep", str(spec), "-o", str(tmp_path / "o" / "r.h5")], "/dev/zero", tmp_path)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a mode-000 file")
def test_unreadable_config_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('plant = "linear"\n')
    cfg.chmod(0)
    refused(capsys, ["simulate", str(cfg)], "permission denied", tmp_path)


def test_set_nested_too_deeply_is_one_line(tmp_path, capsys):
    """`--set gamma=[[[...]]]` raised RecursionError out of the TOML parser."""
    deep = "[" * 3000 + "]" * 3000
    refused(capsys, ["simulate", str(LINEAR), "--set", f"gamma={deep}"], "'gamma'", tmp_path)


@pytest.mark.parametrize("case", sorted(BAD_TEXT))
def test_sweep_bad_spec_or_base_is_one_line(case, tmp_path, capsys):
    data, needle = BAD_TEXT[case]
    bad = tmp_path / "bad.toml"
    bad.write_bytes(data)
    out = tmp_path / "o" / "r.h5"
    refused(capsys, ["sweep", str(bad), "-o", str(out)], needle, tmp_path)
    spec = tmp_path / "s.toml"  # the same content as the spec's base config
    spec.write_text(f'name = "b"\nbase = "{bad}"\n[grid]\ngamma = [0.0]\n')
    refused(capsys, ["sweep", str(spec), "-o", str(out)], needle, tmp_path)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["grad", "tune"])
@pytest.mark.parametrize("case", sorted(BAD_TEXT))
def test_tune_spec_and_its_base_bad_is_one_line(case, command, tmp_path, capsys):
    data, needle = BAD_TEXT[case]
    bad = tmp_path / "bad.toml"
    bad.write_bytes(data)
    out = ["-o", str(tmp_path / "o" / "t.h5")] if command == "tune" else []
    refused(capsys, [command, str(bad), *out], needle, tmp_path)
    spec = tmp_path / "t.toml"
    spec.write_text(TUNE_SPEC.replace(str(LINEAR), str(bad)))
    refused(capsys, [command, str(spec), *out], needle, tmp_path)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        ('source_toml = "x"\n', "unknown key 'source_toml'"),  # was a TypeError
        ("[tune.objective]\nise_weights = 5\n", "[tune.objective]"),  # was a TypeError
        ('[tune.objective]\nise_weights = ["a", 1, 2]\n', "[tune.objective]"),  # a ValueError
        ('[tune.objective]\nhf_weight = "x"\n', "hf_weight must be a finite number"),
        ("[tune.objective]\nbarrier_weight = nan\n", "barrier_weight must be a finite number"),
        ("[tune.objective]\nise_weights = [1.0]\n", "ise_weights takes 3 numbers"),
    ],
)
def test_tune_spec_bad_values_are_one_line(edit, needle, tmp_path, capsys):
    spec = tmp_path / "t.toml"
    text = TUNE_SPEC
    text = edit + text if edit.startswith("source") else text + edit
    spec.write_text(text)
    refused(capsys, ["grad", str(spec)], needle, tmp_path)


def test_tune_refused_mid_run_leaves_nothing(tmp_path, capsys, monkeypatch):
    """A ConfigError from the tuner (e.g. verify on a horizon too short) left the opened
    OUT.h5 and the folder made for it behind."""
    import hafc_jax.tuning.tuner as tuner
    from hafc_jax.closed_loop import ConfigError

    def refuse(*a, **k):
        raise ConfigError("verify needs a longer horizon")

    monkeypatch.setattr(tuner, "tune", refuse)
    spec = tmp_path / "t.toml"
    spec.write_text(TUNE_SPEC)
    out = tmp_path / "o" / "t.h5"
    refused(capsys, ["tune", str(spec), "-o", str(out)], "longer horizon", tmp_path)
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize(
    ("out", "needle"),
    [
        ("/proc/nodir/x.h5", "/proc/nodir does not exist and cannot be made"),
        ("/proc/nodir/deeper/x.h5", "/proc/nodir/deeper does not exist and cannot be made"),
        ("/proc/x.h5", "directory /proc is not writable"),
    ],
)
def test_output_where_nothing_can_be_made_is_named(out, needle, tmp_path, capsys, fake_backend):
    """Fault (b): `-o /proc/nodir/x.h5` was refused as "--max-file-size must be a positive
    size, got 0" (root passes os.access on /proc, whose free space is 0)."""
    spec = tmp_path / "s.toml"
    spec.write_text(OK_SPEC)
    refused(capsys, ["sweep", str(spec), "-o", out, "--no-progress"], needle, tmp_path)
    assert not fake_backend


def test_a_full_disk_is_over_the_file_cap(tmp_path, capsys, fake_backend, monkeypatch):
    """No free space is "over the file cap", not a bad --max-file-size of 0."""
    import shutil as sh

    monkeypatch.setattr(sh, "disk_usage", lambda p: sh._ntuple_diskusage(100, 100, 0))
    spec = tmp_path / "s.toml"
    spec.write_text(OK_SPEC)
    out = tmp_path / "o" / "r.h5"
    refused(capsys, ["sweep", str(spec), "-o", str(out), "--no-progress"], "over the file cap")
    assert not (tmp_path / "o").exists()


# --- results files: HDF5 with bad content --------------------------------------------------------

GOOD_SPEC = 'name = "d"\nbase = "x"\n[grid]\ngamma = [0.0, 10.0]\nmu = [0.0, 1.0]\n'


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "good.h5"
    run_fake_sweep(path, GOOD_SPEC, batch_size=2)
    return path


def _edit(fn):
    def make(good, dst):
        shutil.copy(good, dst)
        with h5py.File(dst, "r+") as f:
            fn(f)
        return dst

    return make


def _replace(name, data):
    def fn(f):
        del f[name]
        f[name] = data

    return fn


def _raw(data):
    def make(good, dst):
        dst.write_bytes(data)
        return dst

    return make


def _empty_hdf5(good, dst):
    h5py.File(dst, "w").close()
    return dst


def _dir(good, dst):
    dst.mkdir()
    return dst


RESULTS = {  # name: (make(good, dst), needle)
    "png": (_raw(PNG), "no HDF5 signature"),
    "random bytes": (_raw(bytes(range(256)) * 8), "no HDF5 signature"),
    "directory": (_dir, "not a regular file"),
    "HDF5, not ours": (_empty_hdf5, "is not a hafc-jax sweep file"),
    "status as strings": (_edit(_replace("status", np.array([b"a"] * 4))), "not numbers"),
    "done as strings": (_edit(_replace("done", np.array([b"a"] * 4))), "not numbers"),
    "param as strings": (_edit(_replace("param_gamma", np.array([b"a"] * 4))), "not numbers"),
}


@pytest.mark.parametrize("case", sorted(RESULTS))
@pytest.mark.parametrize("command", ["inspect", "plot", "analyze", "compare"])
def test_bad_results_file_is_refused_by_every_reader(case, command, good, tmp_path, capsys):
    """The dtype cases raised numpy's UFuncTypeError out of the reader's checks."""
    make, needle = RESULTS[case]
    path = make(good, tmp_path / "bad.h5")
    argv = {
        "plot": ["plot", str(path), "-o", str(tmp_path / "f.png")],
        "compare": ["compare", str(good), str(path), "-o", str(tmp_path / "f.png")],
    }.get(command, [command, str(path)])
    refused(capsys, argv, needle)
    assert not (tmp_path / "f.png").exists()


@pytest.mark.parametrize(
    ("config_json", "needle"),
    [
        ("{oops", "config_json is not JSON"),  # was a JSONDecodeError
        ("[1, 2]", "not a config"),
        (json.dumps({"kp": 1, "ki": [1, 2, 3], "direct": True, "indirect": "none"}), "bad value"),
        (json.dumps({"kp": [1], "ki": [1, 2, 3], "direct": True, "indirect": "none"}), "3 values"),
    ],
)
def test_analyze_bad_config_json_is_one_line(config_json, needle, good, tmp_path, capsys):
    path = _edit(lambda f: f.attrs.__setitem__("config_json", config_json))(good, tmp_path / "c.h5")
    before = path.read_bytes()
    refused(capsys, ["analyze", str(path)], needle)
    assert path.read_bytes() == before


@pytest.mark.parametrize("missing", ["iterates", "iterates/status"])
def test_plot_of_a_damaged_tune_file_is_one_line(missing, tmp_path, capsys):
    """A file with kind = "hafc-tune" but no iterates raised KeyError out of read_tune."""
    path = tmp_path / "t.h5"
    with h5py.File(path, "w") as f:
        f.attrs["kind"] = "hafc-tune"
        for k in ("names", "coords", "quantities", "constraints", "limits"):
            f.attrs[k] = "[]"
        if missing != "iterates":
            for k in ("x", "objective", "quantities"):
                f[f"iterates/{k}"] = np.zeros((1, 1))
    refused(capsys, ["plot", str(path), "-o", str(tmp_path / "f.png")], "damaged tune file")
    assert not (tmp_path / "f.png").exists()


# --- the analysis refuses float32 (fault c) ------------------------------------------------------

FLOAT32_CHECK = """
import hafc_jax
from hafc_jax.analysis import Inputs, PrecisionError, analyze, analyze_batch, margins
from hafc_jax.analysis.margins import margins_flagged
calls = {
    "analyze": lambda: analyze(Inputs(8.0, 36.0, 1e3, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0), "direct"),
    "analyze_batch": lambda: analyze_batch(
        Inputs(8.0, 36.0, 1e3, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0), "direct"
    ),
    "margins": lambda: margins([[2.0]], [[1.0, 1.0, 1.0]]),
    "margins_flagged": lambda: margins_flagged([[2.0]], [[1.0, 1.0, 1.0]]),
}
for name, call in calls.items():
    try:
        call()
        print(name, "ran")
    except PrecisionError as exc:
        print(name, "refused:", exc)
"""


@pytest.mark.parametrize("asked", [False, True])
def test_the_analysis_refuses_float32_unless_asked(asked):
    """After `import hafc_jax` alone (x64 off) the analysis ran silently in float32; now its
    entry points refuse, as simulate does, unless HAFC_JAX_X64=0 asks for float32. In a
    subprocess: the suite runs in x64."""
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_ENABLE_X64", "HAFC_JAX_X64")}
    env |= {"JAX_PLATFORMS": "cpu", **({"HAFC_JAX_X64": "0"} if asked else {})}
    p = subprocess.run([sys.executable, "-c", FLOAT32_CHECK], env=env, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    lines = dict(line.split(" ", 1) for line in p.stdout.strip().splitlines())
    assert set(lines) == {"analyze", "analyze_batch", "margins", "margins_flagged"}, p.stdout
    for name, what in lines.items():
        if asked:
            assert what == "ran", (name, what)
        else:
            assert what.startswith(f"refused: {name}: JAX is in float32"), (name, what)
            assert "hafc_jax.enable_x64()" in what
