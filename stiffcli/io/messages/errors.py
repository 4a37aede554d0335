"""The one error of the raw container readers (MCAP, ROS 1 bag)."""

from __future__ import annotations

__all__ = ["CorruptContainerError"]


class CorruptContainerError(Exception):
    """The file is not a valid container of its format; ``truncated`` when it ends inside a record.

    The raw readers raise it; each container's reader turns it into the LogFormatError a user sees.
    """

    def __init__(self, text: str, *, truncated: bool = False) -> None:
        super().__init__(text)
        self.truncated = truncated
