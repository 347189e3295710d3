"""Exact length of a CDR-serialized ROS 2 message, from its ``ros2msg`` schema text.

Why: ``rclpy.serialization.serialize_message`` under rmw_fastrtps (the Jazzy
wheels' default rmw) returns a buffer of the *estimated* serialized size, which
can be longer than the message: e.g. a 3-joint ``JointState`` comes back with
8 trailing bytes of uninitialized memory. rclpy and Fast CDR ignore such a
tail, but rosbags refuses any message longer than its data plus 3 bytes of
alignment ("CDR message size mismatch"), and a bag would carry stray memory.
What DDS sends, and so what ``ros2 bag record`` stores, is the exact length.
:class:`~sma_nodes.bag.writer.BagWriter` therefore cuts every message to its
exact length (its ``trim_cdr`` option), which also rejects bytes too short for
the type. Messages taken from a raw subscription are already exact
(``exact_length``); the identifier records its own outputs (identified
matrices, damage report, designed gain) from the messages it publishes, and
any caller of the writer may hand it ``serialize_message`` bytes, so the trim
stays.

The length is where rosbags' deserializer for the schema stops (both byte
orders); rosbags, not code of ours, knows CDR. It decodes the message on the
way, which costs about twice a bare walk, but only the writer's
``serialize_message`` input pays it: the rig records its samples as DDS
delivered them.
"""

import struct
from collections.abc import Callable

from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError

__all__ = ["CdrError", "length_function"]


class CdrError(ValueError):
    """Bytes that cannot be a CDR message of the type (too short, bad header)."""


def length_function(type_name: str, definition: str) -> Callable | None:
    """A function ``bytes -> exact length`` for messages of ``type_name``, or None if rosbags
    cannot read the definition (its length is then taken as given)."""
    store = get_typestore(Stores.EMPTY)
    try:
        store.register(get_types_from_msg(definition, type_name))
        msgdef = store.get_msgdef(type_name)
    except (TypesysError, KeyError):  # unparsable, or a type it lacks (wstring, say)
        return None
    readers = {0: msgdef.deserialize_cdr_be, 1: msgdef.deserialize_cdr_le}
    # one size for every message of a type with no string or sequence, else 0
    fixed = msgdef.size_cdr

    def length(data) -> int:
        if len(data) < 4 or data[0] != 0 or data[1] not in readers:
            raise CdrError("no CDR encapsulation header (00 00 or 00 01)")
        if fixed:
            if len(data) < 4 + fixed:
                raise CdrError("data ends inside the message")
            return 4 + fixed
        try:
            return readers[data[1]](memoryview(data)[4:], 0, msgdef.cls, store)[1] + 4
        except (SerdeError, struct.error, IndexError, ValueError):
            raise CdrError("data ends inside the message") from None

    return length
