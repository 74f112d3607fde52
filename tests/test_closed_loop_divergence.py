"""The delay searches of ``closed_loop.divergence`` on a margin that is not monotone in the delay
(issue 19 item 5): the divergence test replaced by a known unstable set, so the true first
unstable delay is known. The scan finds it to its bisections; a bisection from a wide bracket
alone lands beyond it (stable again past the band), as `hafc study aircraft` found on the GTM."""

import numpy as np
import pytest

from hafc_jax.closed_loop import divergence

# per row: an unstable band [a, b], and unstable again from c on
BANDS = np.array([[0.040, 0.070, 0.150], [0.052, 0.060, 0.250], [0.020, 0.300, 0.300]])


class _Cfg:
    delay_max_s = 0.3


@pytest.fixture
def synthetic(monkeypatch):
    calls = []

    def diverges_at(cfg, rows, delays, axes=(1,)):
        d = np.asarray(delays, np.float64)
        k = np.array([r["row"] for r in rows])
        a, b, c = BANDS[k].T
        calls.append(len(rows))
        return ((d >= a) & (d <= b)) | (d >= c)

    monkeypatch.setattr(divergence, "diverges_at", diverges_at)
    return calls


ROWS = [{"row": k} for k in range(len(BANDS))]


def test_the_scan_finds_the_first_unstable_delay(synthetic):
    scan = np.arange(1, 21) * 0.005  # 5 .. 100 ms
    lo, hi = divergence.first_unstable_delay(_Cfg(), ROWS, scan, iterations=6)
    first = BANDS[:, 0]
    assert np.all(lo < first) and np.all(hi >= first)
    assert np.all(hi - lo <= 0.005 / 2**6 + 1e-15)
    assert synthetic[0] == len(ROWS) * scan.size  # the scan is one batch of rows x delays


def test_a_bisection_alone_is_misled_past_the_band(synthetic):
    lo, hi, _ = divergence.delay_bisection(_Cfg(), ROWS, iterations=8, lo=1e-3)
    # row 0: sqrt(1e-3 * 0.3) = 17 ms stable, then 72 ms stable (past the band): it ends at 150 ms
    assert lo[0] > BANDS[0, 1] and hi[0] >= BANDS[0, 2] * (1 - 1e-12)
    # row 2: one band from 20 ms to the top: the bisection is right there
    assert lo[2] < BANDS[2, 0] <= hi[2]


def test_no_unstable_scanned_delay_gives_inf(synthetic):
    scan = np.arange(1, 5) * 0.005  # up to 20 ms: rows 0 and 1 never diverge
    lo, hi = divergence.first_unstable_delay(_Cfg(), ROWS, scan, iterations=3)
    assert np.isinf(hi[0]) and np.isinf(hi[1]) and lo[0] == scan[-1]
    assert hi[2] == pytest.approx(0.020) and 0.015 <= lo[2] < 0.020
    assert hi[2] - lo[2] <= 0.005 / 2**3 + 1e-15


def test_the_shared_batches_give_the_separate_searches_answers(synthetic):
    """``delay_checks`` (the tuner's final check) batches the bisection, the scan and the run
    at the limit together: the same answers as the three searches alone, in ``iterations + 1``
    batches instead of ``2 iterations + 3``."""
    scan = np.arange(1, 21) * 0.005
    b_lo, b_hi, _ = divergence.delay_bisection(_Cfg(), ROWS, 6, 1e-3)
    f_lo, f_hi = divergence.first_unstable_delay(_Cfg(), ROWS, scan, 6)
    at = divergence.diverges_at(_Cfg(), ROWS, np.full(len(ROWS), 0.045))
    separate = len(synthetic)
    d = divergence.delay_checks(_Cfg(), ROWS, scan, 6, limit=0.045, lo=1e-3)
    assert len(synthetic) - separate == 6 + 1 and separate == 2 * 6 + 3
    for got, want in [("bisected_lo", b_lo), ("bisected_hi", b_hi), ("first_unstable_lo", f_lo),
                      ("first_unstable_hi", f_hi), ("diverges_at_limit", at)]:  # fmt: skip
        np.testing.assert_array_equal(d[got], want)
    assert d["diverges_at_limit"].tolist() == [True, False, True]  # 45 ms: in row 0's band
