"""The identifier's trial book fed the rig's messages directly: optional truth, nothing dropped silently."""

import dataclasses

import numpy as np
import pytest

from sma_msgs_py import labels
from sma_msgs_py.convert import (
    SampleKey,
    TrialInfo,
    force_message,
    matrices_message,
    sensor_message,
    trial_message,
)
from sma_nodes.core.structure import chain_structure
from sma_nodes.identifier.assembly import TrialBook

SAMPLES = 20
INFO = TrialInfo("rig", 7, "healthy", 0, 2004, SAMPLES, 5.0, "open_loop/healthy", "running", 3, 0)
TRUTH = chain_structure([1.0, 1.5, 0.8], [12.0, 9.0, 11.0], 0.0, 0.05)


class Book(TrialBook):
    """A trial book that keeps every rejection it reports."""

    def __init__(self):
        super().__init__(
            "rig", lambda kind, reason, trial: self.refused.append((kind, reason, trial))
        )
        self.refused = []


def _announce(book, state, trial=7, **changes):
    return book.on_trial(
        trial_message(dataclasses.replace(INFO, trial=trial, state=state, **changes), 0)
    )


def _samples(book, trial=7, indices=range(SAMPLES)):
    ready = []
    for k in indices:
        key = SampleKey("rig", trial, k)
        stamp = k * 200_000_000
        ready += book.on_sample("measured", sensor_message(key, stamp, np.full(6, 0.01 * k)))
        ready += book.on_sample("excitation", force_message(key, stamp, np.ones(3)))
    return ready


def _truth(trial=7, **matrices):
    values = {"M": TRUTH.M, "D": TRUTH.D, "K": TRUTH.K, **matrices}
    return matrices_message(labels.truth_label(trial), values)


def test_a_complete_trial_without_truth_is_ready_at_once_with_no_truth():
    book = Book()
    _announce(book, "running")
    assert _samples(book) == []
    (ready,) = _announce(book, "complete")
    assert ready.truth is None and ready.info.trial == 7
    assert ready.excitation.shape == (SAMPLES, 3) and book.refused == []


def test_a_truth_that_came_before_completion_is_used_checked():
    book = Book()
    assert book.on_truth(_truth()) == []  # it may overtake its announcement
    _announce(book, "running")
    _samples(book)
    (ready,) = _announce(book, "complete")
    np.testing.assert_array_equal(ready.truth.K, TRUTH.K)
    np.testing.assert_array_equal(ready.truth.M, TRUTH.M)
    # none is waited for after completion: a late one is refused and counted
    assert book.on_truth(_truth()) == []
    assert [(k, t) for k, _, t in book.refused] == [("truth_late", 7)]


@pytest.mark.parametrize(
    "matrices, reason",
    [
        ({"K": TRUTH.K - 20.0 * np.eye(3)}, "true K is not positive definite"),
        (
            {"M": np.eye(2), "D": np.eye(2), "K": np.eye(2)},
            "true M has shape (2, 2), the trial has 3 DOF",
        ),
        ({"D": TRUTH.D - np.eye(3)}, "true D is not positive semi-definite"),
    ],
)
def test_a_malformed_truth_is_rejected_with_its_reason_and_the_trial_identified_without(
    matrices, reason
):
    book = Book()
    _announce(book, "running")
    book.on_truth(_truth(**matrices))
    _samples(book)
    (ready,) = _announce(book, "complete")
    assert ready.truth is None
    ((kind, text, trial),) = book.refused
    assert (kind, trial) == ("truth_invalid", 7)
    assert reason in text and "identified without it" in text


def test_a_truth_without_m_d_k_is_refused_on_arrival():
    book = Book()
    book.on_truth(matrices_message(labels.truth_label(7), {"K": TRUTH.K}))
    assert [(k, t) for k, _, t in book.refused] == [("truth", 7)]
    assert "not M, D, K" in book.refused[0][1]


def test_a_trial_that_ends_unheard_of_is_discarded_with_its_reason():
    book = Book()
    _announce(book, "complete", trial=8)  # its start and samples went before this node heard
    _samples(book, trial=9, indices=range(3))
    _announce(book, "aborted", trial=9, note="no command")
    assert [(info.trial, reason) for info, reason in book.discarded] == [
        (8, "its start announcement was not received (nor any sample)"),
        (
            9,
            "aborted by the plant: no command; its start announcement was not received "
            "(3 measured, 3 excitation came)",
        ),
    ]
    assert [(k, t) for k, _, t in book.refused] == [("unannounced", 8), ("unannounced", 9)]
    # a closed trial's later messages are counted, not silently ignored
    _announce(book, "complete", trial=9)
    _samples(book, trial=9, indices=[4])
    assert [k for k, _, _ in book.refused[2:]] == ["late", "late", "late"]


def test_samples_of_a_trial_never_announced_are_recorded_when_the_next_starts():
    book = Book()
    _samples(book, trial=6, indices=range(5))
    _announce(book, "running")
    assert book.unannounced == [
        (
            6,
            "its 5 measured, 5 excitation came but it was never announced here; dropped when trial 7 started",
        )
    ]
    assert [(k, t) for k, _, t in book.refused] == [("unannounced", 6)]
    # another rig's announcement is counted as foreign
    _announce(book, "running", trial=11, rig="rig2")
    assert book.refused[-1][0] == "foreign"
