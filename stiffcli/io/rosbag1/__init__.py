"""ROS 1 bags (format 2.0): the reader, the raw record scanner and the writer."""

from stiffcli.io.rosbag1.reader import read_rosbag1

__all__ = ["read_rosbag1"]
