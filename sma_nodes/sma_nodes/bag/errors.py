"""Exceptions of the bag package.

Every error raised on purpose derives from :class:`BagError`, itself a
:class:`~sma_nodes.core.support.errors.SmaError`, so ``sma-rig`` prints its message
(one line naming the file and the problem) without a traceback.
"""

from sma_nodes.core.support.errors import SmaError

__all__ = ["BagError", "CorruptBagError", "NotARigBagError", "TruncatedBagError"]


class BagError(SmaError):
    """A bag that cannot be written or read as asked (misuse or bad input)."""


class NotARigBagError(BagError):
    """A directory that is not a rosbag2 bag, or a bag that the rig did not write."""


class CorruptBagError(BagError):
    """A bag file or ``metadata.yaml`` whose bytes are damaged or inconsistent."""


class TruncatedBagError(CorruptBagError):
    """A bag file cut short (no MCAP footer): a recording that did not finish."""
