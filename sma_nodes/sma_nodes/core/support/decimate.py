"""Thinning a sample stream for a viewer by sample index, so that what is shown are true samples."""

import math
from collections import deque

__all__ = ["decimation_step", "Decimation"]


def decimation_step(rate_hz: float, max_rate_hz: float) -> int:
    """The power of two ``k`` that brings ``rate_hz`` down to at most ``max_rate_hz`` (1: keep all).

    A power of two, so that the samples kept at one step are kept at every finer one too:
    streams of one rig whose rates round to neighbouring steps still share their samples.
    ``max_rate_hz`` <= 0 keeps every sample.
    """
    if max_rate_hz <= 0 or rate_hz <= max_rate_hz:
        return 1
    return 2 ** math.ceil(math.log2(rate_hz / max_rate_hz))


class Decimation:
    """Keeps every ``step``-th sample index of a stream, the step following the stream's rate.

    The rate is that of the last ``window`` arrivals, so the step follows a
    lockstep trial within a few dozen samples of its start.
    """

    def __init__(self, max_rate_hz: float, window: int = 64):
        self.max_rate_hz = max_rate_hz
        self.step = 1
        self._arrivals: deque[float] = deque(maxlen=window)

    def keeps(self, index: int, now_s: float) -> bool:
        """Whether to keep sample ``index``, arrived at ``now_s`` (a monotonic time in s)."""
        self._arrivals.append(now_s)
        span = now_s - self._arrivals[0]
        if span > 0:
            self.step = decimation_step((len(self._arrivals) - 1) / span, self.max_rate_hz)
        return index % self.step == 0
