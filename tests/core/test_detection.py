"""The one reading of a campaign's results: signed T, the detection rule and element names."""

import numpy as np

from sma_nodes.core.statistics.detection import (
    case_detections,
    detected_elements,
    element_name,
    locate,
    signed_t,
)


def test_null_t_is_infinite_with_the_sign_of_the_mean_difference():
    healthy = [[10.0, 10.0, 10.0], [10.0, 10.0, 10.0]]
    damaged = [[9.0, 11.0, 10.0], [9.0, 11.0, 10.0]]
    T = signed_t([None, None, 2.5], healthy, damaged)
    assert T.tolist() == [np.inf, -np.inf, 2.5]


def test_detection_needs_p_below_the_level_and_a_loss():
    p = [0.001, 0.001, 0.02, None]
    T = [4.0, -4.0, 3.0, np.inf]
    assert detected_elements(p, T, 0.01).tolist() == [True, False, False, False]
    assert detected_elements(p, T, 0.05).tolist() == [True, False, True, False]
    assert detected_elements(p, T, 0.01, increase=True).tolist() == [False, True, False, False]


def test_element_names_and_a_case_reading():
    assert [element_name(i) for i in range(3)] == ["K11", "K22", "K33"]
    result = {
        "T": [0.1, 5.0, None],
        "T_true": [None, None, None],
        "p": [0.9, 1e-4, 0.0],
        "healthy": {"K_diag": [[20, 20, 10]] * 2, "K_diag_true": [[20, 20, 10]] * 2},
        "damaged": {"K_diag": [[20, 19, 9]] * 2, "K_diag_true": [[20, 19, 9]] * 2},
    }
    reading = case_detections(result, 0.01)
    assert reading["detected"] == [1, 2]
    assert reading["location"] == {"changed": [1, 2], "springs": [3], "exact": True}
    assert reading["elements"][2]["change"] == -0.1
    # the unchanged K11 has a null T_true: no difference, so +inf (never a loss of sign)
    assert reading["elements"][0]["T_true"] == np.inf
    assert locate([2], 3) == {"changed": [2], "springs": [3], "exact": False}


def test_what_limits_a_t_statistic():
    from sma_nodes.core.statistics.detection import what_limits

    assert what_limits(3.0, np.inf) == "identification"  # fixed structure: no scatter
    assert what_limits(3.0, 3.5) == "scatter"  # 0.86 >= 0.8
    assert what_limits(3.0, 4.0) == "both"  # 0.75
    assert what_limits(1.0, 4.0) == "identification"  # 0.25 < 0.5
    assert what_limits(3.0, 3.5, p_true=0.2) == "unexplained"
    assert what_limits(np.inf, 3.5) == "both"  # an infinite mean T against a finite T_true


def test_each_element_gets_one_verdict_of_the_campaigns_vocabulary():
    from sma_nodes.core.statistics.detection import VERDICTS, element_verdicts

    verdicts = element_verdicts([0.5, 0.001, 0.001, None, 0.009], [3.0, 4.0, -4.0, 9.0, 0.0])
    assert verdicts == ["unchanged", "detected", "increased", "unchanged", "unchanged"]
    assert set(verdicts) <= set(VERDICTS)
    assert element_verdicts([0.02], [5.0], significance=0.05) == ["detected"]
