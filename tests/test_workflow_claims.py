"""Issue 11: the README's accuracy statements, tested as stated. NASA's trimgtm and linmodel
(75 kt EAS, 300 ft, nominal; the tables of tests/test_aircraft_trim_linearize.py): trim angles
within 1e-4 deg of NASA's printed values, every principal rotational derivative within 0.6%."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "_nasa_tables", Path(__file__).with_name("test_aircraft_trim_linearize.py")
)
NASA_TABLES = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(NASA_TABLES)


@pytest.fixture(scope="module")
def nominal():
    from hafc_jax.aircraft import linearize, load_gtm, trim

    gtm = load_gtm()
    tr = trim(gtm, 75.0, 300.0, 0)
    return tr, linearize(gtm, tr)


def test_trim_angles_within_1e_4_deg_of_nasa(nominal):
    tr, _ = nominal
    t = NASA_TABLES.NASA_TRIM
    s = np.rad2deg(np.asarray(tr.controls.surfaces))
    got = [np.rad2deg(float(tr.alpha)), s[1], s[0], s[2]]
    want = [t["alpha"], t["elevator"], t["aileron"], t["rudder"]]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-4)


def test_every_principal_derivative_within_0_6_percent_of_nasa(nominal):
    _, lin = nominal
    worst = 0.0
    for name, matrix, i, j in NASA_TABLES.PRINCIPAL:
        ours = float(np.asarray(getattr(lin, matrix))[i, j])
        nasa = NASA_TABLES.NASA[matrix][i, j]
        rel = abs(ours / nasa - 1.0)
        assert rel < 0.006, (name, ours, nasa)
        worst = max(worst, rel)
    assert worst > 0.001  # a real comparison (the README quotes the worst, 0.57%, dqdot/dq)
