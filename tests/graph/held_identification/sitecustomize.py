"""Put on a node process's PYTHONPATH by the signal tests: every identification waits until the file
``SMA_TEST_RELEASE_IDENTIFICATION`` names exists, so a signal sent meanwhile lands while identifying."""

import os
import time
from pathlib import Path

from sma_nodes.identifier import assembly

_RELEASE = Path(os.environ["SMA_TEST_RELEASE_IDENTIFICATION"])
_evaluate = assembly.ReadyTrial.evaluate


def _held(self, config):
    deadline = time.monotonic() + 120  # a test that died before releasing it leaves no process hung
    while not _RELEASE.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    return _evaluate(self, config)


assembly.ReadyTrial.evaluate = _held
