"""The container-independent pieces of the message logs (MCAP, ROS 1 and ROS 2 bags).

``topics`` (what a topic holds, the numbers in its messages), ``payloads`` (a topic's raw messages
as one byte array), ``fixed`` (the whole-topic numpy decoder of fixed-layout types), ``decode``
(the generic decoder: rosbags' type store), ``paths`` (signal paths), ``assemble`` (onto the force
clock), ``merge`` (the time merge), ``compression`` and ``errors`` (the raw readers' chunks and
their one error).
"""

from stiffcli.io.messages.assemble import MessageLog, SignalMap, assemble, assemble_axes, resolve_signal_map
from stiffcli.io.messages.errors import CorruptContainerError
from stiffcli.io.messages.merge import in_time_order, merge_parts
from stiffcli.io.messages.paths import SignalPath, parse_path
from stiffcli.io.messages.payloads import Payloads
from stiffcli.io.messages.topics import TopicData, TopicInfo, extract, numeric_fields

__all__ = [
    "CorruptContainerError",
    "MessageLog",
    "Payloads",
    "SignalMap",
    "SignalPath",
    "TopicData",
    "TopicInfo",
    "assemble",
    "assemble_axes",
    "extract",
    "in_time_order",
    "merge_parts",
    "numeric_fields",
    "parse_path",
    "resolve_signal_map",
]
