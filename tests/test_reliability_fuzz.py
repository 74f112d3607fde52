"""Issue 18, part 2: a fuzz campaign over what a user can hand ``hafc``: generated sim configs,
sweep specs and tune specs (TOML of the right shape with wrong types, values and unknown keys,
and random bytes), ``--set key=value`` strings and argument lists of the sub-commands. Every
outcome is a run that succeeds or one line on stderr with exit 2, never a traceback or another
exit code, and a refusal leaves nothing behind in the output folder.

``hafc_jax.cli.main.main(argv)`` runs in-process. To keep the suite's time, the expensive part of
an accepted input is stubbed where it would compile a simulation: ``simulate`` runs for real a
few times (tiny linear plant, a few steps), then an accepted config is counted as *accepted* (it
passed parsing, validation, the memory cap and the plant build) and not simulated; ``hafc grad``
and ``hafc tune`` stop likewise where the gradient evaluation and the tuner would start. Sweeps
run for real on the TEST-ONLY FAKE closed loop (tests/test_sweep_fake.py).

The outcomes are counted (``OUTCOMES``: cases, runs, accepted, refusals, other = 0) and printed
at the end of each test (``pytest -s``); ``HAFC_FUZZ_EXAMPLES=N`` scales every test's example
count for a longer campaign, e.g.

    HAFC_FUZZ_EXAMPLES=600 python -m pytest tests/test_reliability_fuzz.py -s -p no:randomly \\
        --hypothesis-seed=18
"""

from __future__ import annotations

import collections
import contextlib
import io
import json
import os
import shutil
import tempfile
import tomllib
from pathlib import Path

import h5py
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_reliability_inputs import NUMBERS, VALUE, fake_closed_loop_backend, toml_value
from test_sweep_fake import run_fake_sweep
from workflow_common import TINY_LINEAR_CONFIG

from hafc_jax.cli.main import main
from hafc_jax.closed_loop._config import SimConfig

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "configs" / "linear_damaged_wing.toml"
SCALE = int(os.environ.get("HAFC_FUZZ_EXAMPLES", "0") or 0)
OUTCOMES: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
REAL_SIMULATIONS = 1  # simulate runs for real this many times a session, then is stubbed


def examples(n: int) -> int:
    return SCALE or n


def fuzz_settings(n: int):
    return settings(
        max_examples=examples(n),
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                               HealthCheck.filter_too_much, HealthCheck.data_too_large],
    )  # fmt: skip


class Accepted(Exception):  # noqa: N818 (an outcome, not an error)
    """The input passed every check; the expensive run behind it is stubbed."""


def tree(d: Path) -> dict[str, tuple[int, int] | None]:
    """Every path under ``d`` (folders too), with size and mtime for files."""
    out = {}
    for p in d.rglob("*"):
        rel = str(p.relative_to(d))
        out[rel] = (p.stat().st_size, p.stat().st_mtime_ns) if p.is_file() else None
    return out


def run_cli(family: str, argv: list[str], d: Path) -> str:
    """``main(argv)`` in-process; returns and counts 'run', 'accepted' or 'refusal', and fails
    on anything else (a traceback propagates; another exit code or a many-line error fails)."""
    before = tree(d)
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse and HAFC_JAX_DEVICES
            code = exc.code
        except Accepted:
            code = "accepted"
    e = err.getvalue().strip()
    counts = OUTCOMES[family]
    counts["cases"] += 1
    if code == 0:
        counts["runs"] += 1
        return "run"
    if code == "accepted":
        counts["accepted"] += 1
        return "accepted"
    if code == 2 and e and "\n" not in e and e.startswith("hafc") and ": error: " in e:
        counts["refusals"] += 1
        after = tree(d)
        assert after == before, (argv, e, set(after) ^ set(before))
        return "refusal"
    counts["other"] += 1
    raise AssertionError(f"exit {code!r} for {argv}: stderr {e!r}, stdout {out.getvalue()!r}")


@contextlib.contextmanager
def workdir(base: Path):
    d = Path(tempfile.mkdtemp(dir=base))
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def report(family: str) -> None:
    c = OUTCOMES[family]
    line = ", ".join(f"{k} {c[k]}" for k in ("cases", "runs", "accepted", "refusals", "other"))
    print(f"\nfuzz {family}: {line}")
    path = os.environ.get("HAFC_FUZZ_COUNTS")
    if path:  # the longer campaign records its counts
        data = json.loads(Path(path).read_text()) if Path(path).exists() else {}
        data[family] = dict(c)
        Path(path).write_text(json.dumps(data, indent=1))
    assert c["other"] == 0


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture
def stubs(monkeypatch):
    """simulate: real for the first REAL_SIMULATIONS tiny runs, then Accepted; the gradient
    evaluation of `hafc grad` and the tuner of `hafc tune`: Accepted; sweeps on the fake."""
    import hafc_jax.closed_loop as cl
    import hafc_jax.sweep.backend as backend
    import hafc_jax.tuning as tuning
    import hafc_jax.tuning.tuner as tuner

    real = cl.simulate
    state = {"real": 0}

    def simulate(config, params, **kw):
        if state["real"] < REAL_SIMULATIONS and config.duration_s / config.dt <= 20:
            state["real"] += 1
            return real(config, params, **kw)
        raise Accepted

    def accepted(*a, **k):
        raise Accepted

    monkeypatch.setattr(cl, "simulate", simulate)
    monkeypatch.setattr(tuning, "evaluate", accepted)
    monkeypatch.setattr(tuner, "tune", accepted)
    monkeypatch.setattr(backend, "closed_loop_backend", fake_closed_loop_backend)
    monkeypatch.setattr(backend, "prepare", lambda config: lambda: None)
    return state


# --- strategies -----------------------------------------------------------------------------------

CONFIG_KEYS = [*SimConfig.model_fields, "kp_q", "ki_p", "ref_a_r", "gama", "foo", "learning.gamma"]
TINY = tomllib.loads(TINY_LINEAR_CONFIG)
# values a config key may get: the inputs' generic ones, words of the config's enumerations,
# tables (a [section] is flattened), and sizes around the horizon's limits
WORDS = st.sampled_from(["linear", "gtm", "nasa_synthetic", "sampled", "doublet", "auto", ""])
CONFIG_VALUE = st.one_of(
    VALUE, WORDS, st.dictionaries(st.sampled_from(["gamma", "dt", "x"]), NUMBERS, max_size=2)
)
RAW = st.one_of(
    st.binary(max_size=300),
    st.text(max_size=200).map(str.encode),
    st.sampled_from([b"\x89PNG\r\n\x1a\n" + bytes(200), b"\xef\xbb\xbfplant = 'linear'\n"]),
)


def toml_of(d: dict) -> str:
    """A flat dict (values may be inline tables) as TOML, keys quoted where needed."""
    lines = []
    for k, v in d.items():
        key = k if k.replace("_", "").isalnum() else json.dumps(k)
        lines.append(f"{key} = {toml_value(v)}")
    return "\n".join(lines) + "\n"


def tiny_config() -> dict:
    return {**TINY, "duration_s": 0.05, "save_every": 1}  # five steps


CONFIGS = st.one_of(
    st.builds(
        lambda extra, drop: {**{k: v for k, v in tiny_config().items() if k not in drop}, **extra},
        st.dictionaries(st.sampled_from(CONFIG_KEYS), CONFIG_VALUE, max_size=3),
        st.sets(st.sampled_from(sorted(TINY)), max_size=2),
    ).map(lambda d: toml_of(d).encode()),
    RAW,
)
SET_KEY = st.one_of(st.sampled_from(CONFIG_KEYS), st.text(max_size=6))
SET_VALUE = st.one_of(
    st.text(max_size=12),
    NUMBERS.map(toml_value),
    st.sampled_from(["[1, 2, 3]", "[[[", "{a = 1}", "1e999", "-0", '"4"', "true", "1_000"]),
    st.integers(1, 4000).map(lambda n: "[" * n + "]" * n),
)
SETS = st.lists(
    st.one_of(st.builds(lambda k, v: f"{k}={v}", SET_KEY, SET_VALUE), st.text(max_size=8)),
    max_size=3,
)


@fuzz_settings(40)
@given(data=CONFIGS, sets=SETS, json_out=st.booleans())
@example(data=(toml_of(tiny_config())).encode(), sets=[], json_out=True)  # a real run
@example(data=b"\x89PNG\r\n\x1a\n" + bytes(range(256)), sets=[], json_out=False)  # fault (a)
@example(data=toml_of(tiny_config()).encode(), sets=["gamma=" + "[" * 3000 + "]" * 3000],
         json_out=False)  # fmt: skip
def test_fuzz_simulate_configs_and_sets(data, sets, json_out, base, stubs):
    with workdir(base) as d:
        cfg = d / "c.toml"
        cfg.write_bytes(data)
        argv = ["simulate", str(cfg), *(x for s in sets for x in ("--set", s))]
        run_cli("simulate", argv + (["--json"] if json_out else []), d)


def test_fuzz_simulate_counts():
    report("simulate")


# sweep specs: the top level, [output] and [[figure]] with wrong types and unknown keys; the
# grid from test_reliability_inputs' VALUE (its own fuzz test covers grids and zips)
SPEC_TOP = st.fixed_dictionaries(
    {},
    optional={
        "name": st.one_of(st.just("f"), VALUE),
        "base": st.one_of(st.just("fake.toml"), VALUE),
        "description": VALUE,
        "zip": VALUE,
        "overrides": st.one_of(
            VALUE, st.dictionaries(st.sampled_from(["n_time", "dt", "x"]), NUMBERS, max_size=2)
        ),
        "unknown": VALUE,
    },
)
SPEC_OUTPUT = st.dictionaries(
    st.sampled_from(["histories", "history_stride", "gradients", "objective", "bogus"]),
    st.one_of(VALUE, st.just(["gamma"]), st.just({"hf_weight": 1.0})),
    max_size=2,
)
SPEC_FIGURE = st.dictionaries(
    st.sampled_from(["kind", "file", "select", "metric", "x", "y", "bogus"]),
    st.one_of(VALUE, st.sampled_from(["time", "metric", "a.png", "gamma"])),
    max_size=3,
)
SPEC_GRID = st.dictionaries(
    st.sampled_from(["gamma", "mu", "seed", "nu"]), st.one_of(VALUE, st.just([0.0, 10.0])),
    min_size=0, max_size=2,
)  # fmt: skip


def spec_text(top, grid, output, figures) -> str:
    top = {"name": "f", "base": "fake.toml", **top}
    text = "".join(f"{k} = {toml_value(v)}\n" for k, v in top.items())
    text += "[grid]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in grid.items())
    if output:
        text += "[output]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in output.items())
    for fig in figures:
        text += "[[figure]]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in fig.items())
    return text


SPECS = st.one_of(
    st.builds(spec_text, SPEC_TOP, SPEC_GRID, SPEC_OUTPUT, st.lists(SPEC_FIGURE, max_size=2)).map(
        str.encode
    ),
    RAW,
)


@fuzz_settings(60)
@given(data=SPECS, batch=st.one_of(st.none(), st.integers(-1, 5).map(str), st.text(max_size=3)))
@example(data=b'name = "f"\nbase = "fake.toml"\n[grid]\ngamma = [0.0, 10.0]\n', batch="1")
@example(data=b"\x00\xff" * 40, batch=None)
def test_fuzz_sweep_specs(data, batch, base, stubs):
    with workdir(base) as d:
        spec = d / "s.toml"
        spec.write_bytes(data)
        argv = ["sweep", str(spec), "-o", str(d / "o" / "r.h5"), "--no-progress"]
        argv += ["--memory-cap", "256MiB"] + ([] if batch is None else ["--batch-size", batch])
        if run_cli("sweep", argv, d) == "run":
            assert sorted(p.name for p in (d / "o").iterdir()) == ["r.h5"]


def test_fuzz_sweep_counts():
    report("sweep")


# tune specs: [tune] keys of every type, parameters, objective and constraints
TUNE_KEYS = ["optimizer", "learning_rate", "schedule", "steps", "starts", "seed", "method",
             "trust_radius", "trust_min", "trust_max", "backoff", "verify", "scan", "mode", "map",
             "check_iterations", "patience", "bogus"]  # fmt: skip
PARAM = st.one_of(
    st.fixed_dictionaries(
        {"bounds": st.one_of(st.lists(NUMBERS, max_size=3), VALUE)},
        optional={
            "coords": st.one_of(st.sampled_from(["log", "linear"]), VALUE),
            "start": st.one_of(st.lists(NUMBERS, max_size=2), VALUE),
            "bogus": VALUE,
        },
    ),  # fmt: skip
    VALUE,
)


def tune_text(top, table, params, objective, constraints) -> str:
    top = {"name": "t", "base": str(LINEAR), **top}
    text = "".join(f"{k} = {toml_value(v)}\n" for k, v in top.items())
    text += "[tune]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in table.items())
    text += "[tune.parameters]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in params.items())
    text += "[tune.objective]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in objective.items())
    text += "[tune.constraints]\n" + "".join(
        f"{k} = {toml_value(v)}\n" for k, v in constraints.items()
    )
    return text


TUNES = st.one_of(
    st.builds(
        tune_text,
        st.dictionaries(
            st.sampled_from(["name", "base", "overrides", "source_toml", "x"]), VALUE, max_size=2
        ),  # fmt: skip
        st.dictionaries(st.sampled_from(TUNE_KEYS), st.one_of(VALUE, WORDS), max_size=3),
        st.dictionaries(st.sampled_from(["gamma", "mu", "kp_q", "nu"]), PARAM, max_size=2),
        st.dictionaries(
            st.sampled_from(["ise_weights", "hf_weight", "effort_weight", "x"]), VALUE, max_size=2
        ),
        st.dictionaries(
            st.sampled_from(["min_delay_margin_s", "max_hf_fraction", "min_gain"]),
            VALUE,
            max_size=2,
        ),  # fmt: skip
    ).map(str.encode),
    RAW,
)
GOOD_TUNE = (
    f'name = "t"\nbase = "{LINEAR}"\n[tune]\nsteps = 1\ncheck_iterations = 0\n'
    '[tune.parameters]\ngamma = {bounds = [10.0, 1e4], coords = "log", start = [100.0]}\n'
)


@fuzz_settings(40)
@given(data=TUNES, command=st.sampled_from(["grad", "tune"]), sets=SETS)
@example(data=GOOD_TUNE.encode(), command="grad", sets=[])
@example(data=GOOD_TUNE.encode(), command="tune", sets=["duration_s=0.5"])
@example(data=('source_toml = "x"\n' + GOOD_TUNE).encode(), command="grad", sets=[])
@example(data=(GOOD_TUNE + "[tune.objective]\nise_weights = 5\n").encode(), command="grad",
         sets=[])  # fmt: skip
def test_fuzz_tune_specs(data, command, sets, base, stubs):
    with workdir(base) as d:
        spec = d / "t.toml"
        spec.write_bytes(data)
        argv = [command, str(spec), *(x for s in sets for x in ("--set", s))]
        if command == "tune":
            argv += ["-o", str(d / "o" / "t.h5"), "--no-progress"]
        run_cli("tune spec", argv, d)


def test_fuzz_tune_counts():
    report("tune spec")


# argument lists: each sub-command's options with generated values, over good and bad files


@pytest.fixture(scope="module")
def files(base):
    """Inputs the argument lists point at (read-only; analyze gets a copy)."""
    f = base / "inputs"
    f.mkdir()
    good = f / "good.h5"
    run_fake_sweep(good, 'name = "g"\nbase = "x"\n[grid]\ngamma = [0.0, 10.0]\nmu = [0.0, 1.0]\n')
    (f / "bin.h5").write_bytes(bytes(range(256)))
    (f / "text.h5").write_text("not hdf5\n")
    (f / "dir.h5").mkdir()
    h5py.File(f / "foreign.h5", "w").close()
    (f / "spec.toml").write_text('name = "a"\nbase = "fake.toml"\n[grid]\ngamma = [0.0, 1.0]\n')
    (f / "tiny.toml").write_text(toml_of(tiny_config()))
    (f / "tune.toml").write_text(GOOD_TUNE)
    return f


RESULT_FILES = ["good.h5", "bin.h5", "text.h5", "dir.h5", "foreign.h5", "missing.h5"]
TOKEN = st.one_of(
    st.text(max_size=8), st.sampled_from(["-1", "0", "1", "nan", "1e400", "--", "-", "q", "gamma"])
)
OPTIONS = {  # command: {option: values} (a value None: a flag)
    "inspect": {"-n": TOKEN},
    "plot": {
        "--kind": st.one_of(st.sampled_from(["time", "weights", "metric", "heatmap"]), TOKEN),
        "--select": st.one_of(st.sampled_from(["gamma=10", "mu=0,gamma=0", "nu=1"]), TOKEN),
        "--component": TOKEN,
        "--weights": st.sampled_from(["direct", "indirect", "x"]),
        "--metric": st.one_of(st.sampled_from(["ise:q", "hf_fraction", "ise:z"]), TOKEN),
        "--x": st.sampled_from(["gamma", "mu", "nu", ""]),
        "--y": st.sampled_from(["gamma", "mu", "nu", ""]),
        "--title": TOKEN,
    },  # fmt: skip
    "analyze": {"--gamma-mode": st.sampled_from(["norm", "axis_max", "bogus"])},
    "compare": {
        "--metric": st.one_of(st.sampled_from(["ise:q", "hf_fraction"]), TOKEN),
        "--x": st.sampled_from(["gamma", "mu", "nu"]),
        "--relative": None,
        "--no-figure": None,
        "--select": TOKEN,
    },  # fmt: skip
    "sweep": {
        "--resume": None,
        "--overwrite": None,
        "--batch-size": st.one_of(st.integers(-2, 10).map(str), TOKEN),
        "--memory-cap": st.sampled_from(["256MiB", "1KiB", "0", "x", "1e30"]),
        "--max-file-size": st.sampled_from(["1GiB", "1KB", "0", "y"]),
        "--set": st.sampled_from(["n_time=3", "dt=x", "novalue", "=1"]),
        "--block-size": TOKEN,
        "--shard-dir": TOKEN,
    },  # fmt: skip
    "simulate": {"--set": st.builds(lambda k, v: f"{k}={v}", SET_KEY, SET_VALUE), "--json": None},
    "grad": {"--json": None, "--set": st.sampled_from(["gamma=1", "duration_s=x", "k"])},
    "tune": {"--overwrite": None, "--no-check": None, "--json": None, "--no-progress": None},
}


@st.composite
def argv_lists(draw):
    cmd = draw(st.sampled_from(sorted(OPTIONS)))
    if cmd in ("inspect", "plot", "analyze"):
        pos = [draw(st.sampled_from(RESULT_FILES))]
    elif cmd == "compare":
        pos = [draw(st.sampled_from(RESULT_FILES)), draw(st.sampled_from(RESULT_FILES))]
    else:
        pos = [draw(st.sampled_from({"sweep": "spec.toml", "simulate": "tiny.toml"}.get(
            cmd, "tune.toml")))]  # fmt: skip
        pos = draw(st.sampled_from([pos, pos, ["bin.h5"], ["dir.h5"], ["missing.h5"]]))
    opts = []
    for _ in range(draw(st.integers(0, 3))):
        name = draw(st.sampled_from(sorted(OPTIONS[cmd])))
        values = OPTIONS[cmd][name]
        opts += [name] if values is None else [name, draw(values)]
    if cmd in ("plot", "compare", "sweep", "tune"):  # an output in the work folder, or not
        opts += draw(
            st.sampled_from(
                [
                    ["-o", "OUT/x.png" if cmd in ("plot", "compare") else "OUT/x.h5"],
                    ["-o", "OUT"],
                    ["-o", "OUT/a/b/c.h5"],
                    [],
                ]
            )
        )
    extra = draw(st.lists(TOKEN, max_size=1))  # fmt: skip
    return cmd, pos, opts + extra


@fuzz_settings(60)
@given(case=argv_lists())
@example(case=("inspect", ["good.h5"], ["-n", "2"]))
@example(case=("sweep", ["spec.toml"], ["-o", "OUT/x.h5"]))
@example(case=("sweep", ["spec.toml"], ["-o", "/proc/nodir/x.h5"]))  # fault (b)
@example(case=("inspect", ["good.h5"], ["-n"]))  # argparse: now one line
def test_fuzz_argument_lists(case, base, files, stubs):
    cmd, pos, opts = case
    with workdir(base) as d:
        paths = []
        for p in pos:
            if cmd == "analyze" and p == "good.h5":  # analyze writes into its file: a copy
                paths.append(str(Path(shutil.copy(files / p, d / p))))
            else:
                paths.append(str(files / p))
        opts = [str(d / o[4:]) if o.startswith("OUT") else o for o in opts]
        if cmd == "sweep" and "-o" not in opts:
            opts += ["-o", str(d / "default.h5")]
        if cmd == "tune" and "-o" not in opts:
            opts += ["-o", str(d / "t.h5")]
        if cmd == "compare" and "-o" not in opts:
            opts += ["--no-figure"]  # the default figure goes beside A, outside the work folder
        if cmd == "plot" and "-o" not in opts:
            opts += ["-o", str(d / "p.png")]
        before = tree(files)
        run_cli("argv", [cmd, *paths, *opts], d)
        assert tree(files) == before  # the shared inputs are never changed


def test_fuzz_argument_counts():
    report("argv")
