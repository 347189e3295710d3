"""Rig bags: rosbag2 bags in the MCAP layout (ROS 2 Jazzy), one file per trial, crash-safe.

* :class:`BagWriter` / :class:`TopicInfo` -- record (``writer``);
* :func:`open_bag` / :class:`Bag` / :func:`decode` -- check and read (``reader``);
* :func:`repair_bag` -- recover a bag whose recorder died (``repair``).

A bag is a directory holding ``metadata.yaml`` (rosbag2 version 9) and
``<name>_<k>.mcap`` files, one per trial, that ``ros2 bag info/play``,
rosbags, mcap and Foxglove read as they are. See the module docstrings of
:mod:`.writer` (layout, trial splitting, durability), :mod:`.records` (the
MCAP metadata records marking trial boundaries), :mod:`.metadata` and
:mod:`.repair`.

Nothing here imports rclpy except :func:`decode`.
"""

from .errors import BagError, CorruptBagError, NotARigBagError, TruncatedBagError
from .reader import Bag, BagMessage, FileSummary, TopicSummary, decode, open_bag
from .records import TrialRecord
from .repair import FileRepair, RepairReport, repair_bag
from .writer import BagWriter, TopicInfo

__all__ = [
    "Bag",
    "BagError",
    "BagMessage",
    "BagWriter",
    "CorruptBagError",
    "FileRepair",
    "FileSummary",
    "NotARigBagError",
    "RepairReport",
    "TopicInfo",
    "TopicSummary",
    "TrialRecord",
    "TruncatedBagError",
    "decode",
    "open_bag",
    "repair_bag",
]
