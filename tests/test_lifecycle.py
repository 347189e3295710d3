"""The one trial lifecycle of the trial book and the recorder."""

import dataclasses

from sma_msgs_py.convert import TrialInfo
from sma_nodes.identifier.lifecycle import EARLY_LIMIT, TrialLifecycle

INFO = TrialInfo("rig", 7, "healthy", 0, 2004, 100, 5.0, "open_loop/healthy", "running", 3, 0)


def _announce(lifecycle, trial, state):
    return lifecycle.announce(dataclasses.replace(INFO, trial=trial, state=state))


def test_items_that_overtake_their_start_wait_for_it_in_arrival_order():
    lifecycle = TrialLifecycle("rig")
    for item in range(3):
        assert lifecycle.hold(7, "a" if item % 2 else "b", item) is None
    assert lifecycle.hold(8, "a", "other") is None
    change = _announce(lifecycle, 7, "running")
    assert change.started and change.early == [("b", 0), ("a", 1), ("b", 2)]
    # one trial runs at a time: what waited for trial 8 is gone
    assert _announce(lifecycle, 8, "running").early == []


def test_each_stream_of_a_trial_keeps_at_most_the_limit():
    lifecycle = TrialLifecycle("rig")
    assert all(lifecycle.hold(7, "a", i) is None for i in range(EARLY_LIMIT))
    assert lifecycle.hold(7, "a", "one more") == "full"
    assert lifecycle.hold(7, "b", "another stream") is None


def test_a_start_supersedes_the_trial_still_running_and_closed_trials_stay_closed():
    lifecycle = TrialLifecycle("rig")
    _announce(lifecycle, 6, "running")
    _announce(lifecycle, 6, "complete")
    _announce(lifecycle, 7, "running")
    change = _announce(lifecycle, 8, "running")
    assert [info.trial for info in change.superseded] == [7]
    assert sorted(lifecycle.open) == [6, 8]
    assert lifecycle.is_closed(7) and lifecycle.hold(7, "a", 0) == "closed"
    assert _announce(lifecycle, 7, "complete") is None


def test_an_end_without_a_start_is_unannounced_only_if_items_waited():
    lifecycle = TrialLifecycle("rig")
    assert not _announce(lifecycle, 7, "complete").unannounced
    lifecycle.hold(9, "a", 0)
    assert _announce(lifecycle, 9, "complete").unannounced
    assert lifecycle.announce(dataclasses.replace(INFO, rig="other")) is None
