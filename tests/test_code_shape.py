"""The code's shape (issue 17 item 6), read from the source with ``ast``: no function in
hafc_jax/ longer than 80 lines or taking more than 10 parameters (``self``/``cls`` not counted;
``*args`` and ``**kwargs`` count one each), but for the named exceptions below."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "hafc_jax"
MAX_LINES = 80
MAX_PARAMS = 10
# No exceptions left: the analysis' entry points, the last two (11 parameters), take an
# ``analysis.Inputs`` since issue 17's stop 34. A new one is named here with its reason.
PARAM_EXCEPTIONS: set[tuple[str, str]] = set()


def _functions():
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                yield rel, node


def _n_params(f) -> int:
    a = f.args
    names = [x.arg for x in (*a.posonlyargs, *a.args)]
    n = len(names) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)
    return n - (names[:1] in (["self"], ["cls"]))


def test_no_function_is_longer_than_80_lines():
    long = [f"{rel}:{f.lineno} {f.name} ({f.end_lineno - f.lineno + 1} lines)"
            for rel, f in _functions() if f.end_lineno - f.lineno + 1 > MAX_LINES]  # fmt: skip
    assert not long, "functions over 80 lines:\n" + "\n".join(long)


def test_no_function_takes_more_than_10_parameters():
    many = [f"{rel}:{f.lineno} {f.name} ({_n_params(f)} parameters)"
            for rel, f in _functions()
            if _n_params(f) > MAX_PARAMS and (rel, f.name) not in PARAM_EXCEPTIONS]  # fmt: skip
    assert not many, "functions over 10 parameters:\n" + "\n".join(many)


def test_the_exceptions_are_still_needed():
    """An exception that no longer applies is removed from the list, not kept as a licence."""
    still = {(rel, f.name) for rel, f in _functions() if _n_params(f) > MAX_PARAMS}
    assert PARAM_EXCEPTIONS <= still, PARAM_EXCEPTIONS - still


def test_the_counting_sees_a_long_function_and_many_parameters():
    """The scanner itself: a synthetic function of 81 lines and 11 parameters is caught."""
    src = "def f(self, a, b, c, d, e, f, g, h, i, *args, k=1, **kw):\n" + "    x = 1\n" * 80
    f = ast.parse(src).body[0]
    assert f.end_lineno - f.lineno + 1 == 81
    assert _n_params(f) == 12  # self not counted: 9 positional + *args + k + **kw
