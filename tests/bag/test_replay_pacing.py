"""``bag_replay`` paced on acknowledgements: a slow subscriber in another process misses nothing."""

from pathlib import Path

import pytest

from ..graph.harness import fresh_domain
from .counting_subscriber import recorded_digests, replay_to_subscriber

BAG = Path(__file__).resolve().parents[2] / "bags" / "samples__design"


@pytest.mark.slow
@pytest.mark.parametrize("wait_for_all_acked_ms", [0, -1], ids=["pacing", "no_pacing"])
def test_a_slow_subscriber_gets_every_message_in_order_only_with_pacing(tmp_path, wait_for_all_acked_ms):
    """Every topic of a shipped bag at rate 0 to a subscriber sleeping 1 ms per message."""
    expected = recorded_digests(BAG)
    received, log = replay_to_subscriber(BAG, tmp_path, fresh_domain(), sleep_ms=1.0,
                                         parameters={"rate": 0.0, "wait_for_all_acked_ms": wait_for_all_acked_ms})
    counts = {t: len(d) for t, d in received["topics"].items()}
    print(f"wait_for_all_acked_ms={wait_for_all_acked_ms}: received {counts} of {({t: len(d) for t, d in expected.items()})}")
    if wait_for_all_acked_ms >= 0:
        assert received["topics"] == expected, log
        assert sum(counts.values()) == 24015
    else:
        assert sum(counts.values()) < sum(len(d) for d in expected.values()), "no loss without pacing"
    assert "Traceback" not in log
