"""Thinning a sample stream by index for a viewer."""

import pytest

from sma_nodes.core.support.decimate import Decimation, decimation_step


@pytest.mark.parametrize(
    "rate, limit, step",
    [(5.0, 50.0, 1), (50.0, 50.0, 1), (51.0, 50.0, 2), (2000.0, 50.0, 64), (2000.0, 0.0, 1)],
)
def test_the_step_is_the_smallest_power_of_two_within_the_limit(rate, limit, step):
    assert decimation_step(rate, limit) == step
    assert limit <= 0 or rate / step <= limit


def test_a_lockstep_stream_keeps_true_indices_at_about_the_limit():
    decimation = Decimation(50.0)
    kept = [i for i in range(4000) if decimation.keeps(i, i / 2000.0)]  # 2 kHz for 2 s
    assert decimation.step == 64
    late = [i for i in kept if i >= 200]  # once the window is full
    assert all(i % 64 == 0 for i in late) and len(late) == len(range(256, 4000, 64))


def test_a_realtime_stream_loses_nothing():
    decimation = Decimation(50.0)
    assert all(decimation.keeps(i, i * 0.2) for i in range(100))  # 5 Hz
