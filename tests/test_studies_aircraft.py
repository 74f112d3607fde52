"""The README's verdict on the aircraft's closed loop as a predictor (issue 20 item 3), on two of
the study's scenarios (``hafc study aircraft`` runs all 21): in damage case 2 (vertical tail off)
it says there is no margin, and the simulation diverges without delay; in case 4 its predicted
delay margin is within 10% of the first delay the simulation diverges at (found by a scan and a
bisection, independently of any analysis), where the paper's is optimistic by more than 10%."""

import numpy as np

from hafc_jax.studies import aircraft_prediction as ap


def test_the_aircraft_loop_predicts_the_first_destabilising_delay():
    # the study's scan spacing (2.5 ms) to 160 ms: 64 delays x 2 scenarios, one chunk
    scan = ap.SCAN_S[:64]
    study = ap.run_study(cases=(2, 4), speeds=(100.0,), iterations=4, scan=scan,
                         plain_bisection=False)  # fmt: skip
    assert np.isclose(scan[-1], 0.16)
    case2, case4 = study["table"]
    assert case2["diverges_undelayed"] and case2["aircraft_growth_per_s"] > 1.0
    assert case2["aircraft_s"] == 0.0 and case2["paper_s"] > 0.04  # the paper sees a margin
    assert not case4["diverges_undelayed"]
    assert abs(case4["aircraft_error"]) < 0.10, case4
    assert case4["paper_error"] > 0.10, case4
    assert case4["stable_at_aircraft_s"] and not case4["stable_at_paper_s"]
