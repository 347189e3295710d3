"""A node's tally of dropped messages: every one counted by reason, each reason logged once per trial."""

from sma_nodes.nodes.common import Rejections


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(text)


def test_every_drop_is_counted_and_each_reason_logged_once_per_trial():
    logger = Logger()
    rejected = Rejections(logger, "messages")
    for trial in (7, 7, 8, 7):
        rejected("late", f"sample of trial {trial} came late", trial)
    rejected("foreign", "of rig 'rig2'")
    rejected("foreign", "of rig 'rig3'")
    assert rejected.counts == {"late": 4, "foreign": 2} and rejected.total == 6
    assert logger.lines == [
        "rejecting messages (late): sample of trial 7 came late",
        "rejecting messages (late): sample of trial 8 came late",
        "rejecting messages (foreign): of rig 'rig2'",
    ]
