"""ROS 2 bags: one reader for a bag folder or a bare ``.db3``, its storages behind a small table,
and the writer."""

from stiffcli.io.rosbag2.reader import read_rosbag2

__all__ = ["read_rosbag2"]
