"""``[output] gradients = ["gamma", "mu"]`` (hafc_jax/sweep/gradients.py, docs/hdf5.md): the
stored dJ/dln(p) against central differences of the objective from independent forward runs
(``simulate``, one per point and step), the stored J against ``simulate``'s, a resume that
recomputes the gradient rows bitwise, and the one-line errors for a bad name or a parameter
with no logarithm. The tiny linear plant of tests/workflow_common.py (no trim, 1 s)."""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest
from workflow_common import TINY_LINEAR_CONFIG

pytest.importorskip("hafc_jax.closed_loop")

GRID = """
[grid]
gamma = [300.0, 3000.0]
mu = [0.05, 0.5]
"""


def _spec(d, output: str, grid: str = GRID) -> str:
    cfg = d / "tiny.toml"
    cfg.write_text(TINY_LINEAR_CONFIG)
    spec = d / "grad.toml"
    spec.write_text(f'name = "grad"\nbase = "{cfg}"\n{grid}\n[output]\n{output}\n')
    return str(spec)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    from hafc_jax.cli.main import main

    d = tmp_path_factory.mktemp("grad")
    spec = _spec(d, 'histories = false\ngradients = ["gamma", "mu"]')
    out = d / "grad.h5"
    assert main(["sweep", spec, "-o", str(out), "--no-progress"]) == 0
    return d, spec, out


def _read(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][...] for k in f if isinstance(f[k], h5py.Dataset)}, dict(f.attrs)


def test_stored_gradient_is_the_central_difference_of_forward_runs(swept):
    """The reference: forward runs (``simulate_batch``, the closed loop's batched ``simulate``,
    at the sweep's batch of 4 so nothing new compiles), not the gradient function."""
    import json

    from hafc_jax.closed_loop import default_params, load_config, simulate_batch, stack_params
    from hafc_jax.tuning.objective import Objective, objective_value

    d, _, out = swept
    data, attrs = _read(out)
    assert (data["done"] == 1).all()
    assert attrs["gradients"] == '["gamma", "mu"]'
    cfg = load_config(d / "tiny.toml")
    obj = Objective()  # the default the sweep documents (attrs objective_json)
    assert json.loads(attrs["objective_json"]) == dataclasses.asdict(obj) | {
        "ise_weights": list(obj.ise_weights)
    }

    def J(points):  # [(gamma, mu), ...] -> objective of each, forward runs in batches of 4
        out = []
        for a in range(0, len(points), 4):
            chunk = points[a : a + 4]
            chunk = chunk + [chunk[-1]] * (4 - len(chunk))
            ps = stack_params([default_params(cfg, gamma=g, mu=m) for g, m in chunk])
            m = simulate_batch(cfg, ps).metrics
            out += list(np.asarray(objective_value(obj, m, cfg.duration_s)))
        return np.array(out[: len(points)])

    h = 1e-4  # in ln p: truncation ~h^2, rounding ~1e-16/h, both far below 1e-5
    rows = (0, 3)  # two corners of the 2 x 2 grid
    pts = []
    for row in rows:
        g, mu = float(data["param_gamma_q"][row]), float(data["param_mu_q"][row])
        e, f = np.exp(h), np.exp(-h)
        pts += [(g, mu), (g * e, mu), (g * f, mu), (g, mu * e), (g, mu * f)]
    v = J(pts).reshape(len(rows), 5)
    for k, row in enumerate(rows):
        j0, jg_p, jg_m, jm_p, jm_m = v[k]
        np.testing.assert_allclose(data["objective"][row], j0, rtol=1e-9)
        fd_g, fd_mu = (jg_p - jg_m) / (2 * h), (jm_p - jm_m) / (2 * h)
        assert abs(fd_g) > 1e-3 * j0  # derivatives that mean something
        assert abs(fd_mu) > 1e-6 * j0
        np.testing.assert_allclose(data["dobjective_dln_gamma"][row], fd_g, rtol=1e-5)
        np.testing.assert_allclose(data["dobjective_dln_mu"][row], fd_mu, rtol=1e-5)


def test_gradient_rows_resume_like_the_metrics(swept, tmp_path):
    """Rows not marked done (as a SIGKILL leaves them) are recomputed by --resume: the file
    ends bitwise equal to the uninterrupted one."""
    import shutil

    from hafc_jax.cli.main import main

    _, spec, out = swept
    part = tmp_path / "part.h5"
    shutil.copy(out, part)
    with h5py.File(part, "r+") as f:
        for k in ("objective", "dobjective_dln_gamma", "dobjective_dln_mu", "ise"):
            f[k][1:3] = np.nan
        f["done"][1:3] = 0
    assert main(["sweep", spec, "-o", str(part), "--resume", "--no-progress"]) == 0
    a, _ = _read(out)
    b, _ = _read(part)
    for k in ("objective", "dobjective_dln_gamma", "dobjective_dln_mu", "ise", "done"):
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.parametrize(
    "output, grid, words",
    [
        ('gradients = ["gama"]', GRID, ["unknown run parameter 'gama'", "did you mean 'gamma'"]),
        ('gradients = ["eas_kt"]', GRID, ["eas_kt", "trim"]),
        ('gradients = ["damage_case"]', GRID, ["damage_case", "integer"]),
        ('gradients = ["mu"]', "[grid]\ngamma = [1.0]\nmu = [0.0, 1.0]", ["mu = 0", "grid.mu"]),
        ('gradients = ["lam"]', GRID, ["lam = 0", "base config"]),
        ('gradients = ["gamma"]\nobjective = {ise_weight = [1, 1, 1]}', GRID, ["ise_weight'"]),
    ],
)
def test_bad_gradient_is_one_line_error(tmp_path, capsys, output, grid, words):
    from hafc_jax.cli.main import main

    spec = _spec(tmp_path, output, grid)
    assert main(["sweep", spec, "-o", str(tmp_path / "x.h5"), "--no-progress"]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "x.h5").exists()


def test_objective_keys_are_the_dataclass_fields():
    from hafc_jax.sweep.gradients import OBJECTIVE_KEYS
    from hafc_jax.tuning.objective import Objective

    assert OBJECTIVE_KEYS == tuple(f.name for f in dataclasses.fields(Objective))
