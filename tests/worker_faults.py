"""Faults of a ``compare --jobs`` worker process, as module-level functions that a spawned worker
can import by name."""

from __future__ import annotations

import os
import struct
import sys


def half_a_result() -> None:
    """Die in the middle of sending a result: the length of a 1 MiB message, 100 bytes of it, and
    the end of the process (as a worker killed while it writes a large result)."""
    frame = sys._getframe()
    while "result_queue" not in frame.f_locals:  # the executor's worker loop holds the pipe
        assert frame.f_back is not None
        frame = frame.f_back
    writer = frame.f_locals["result_queue"]._writer
    os.write(writer.fileno(), struct.pack("!i", 1 << 20) + b"x" * 100)
    os._exit(1)
