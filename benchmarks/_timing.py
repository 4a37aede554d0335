"""The timing the benchmark scripts share."""

from __future__ import annotations

import time
from collections.abc import Callable


def best(fn: Callable[[], object], repeat: int) -> float:
    """The shortest wall time [s] of ``repeat`` calls of ``fn``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def peak_rss_code(args: list[str], prelude: str = "") -> str:
    """A Python program that runs ``stiffcli ARGS`` (after ``prelude``) and prints its peak resident
    size [KiB]: VmHWM, which belongs to the new process image (ru_maxrss would keep a parent's
    peak across exec), or ru_maxrss where /proc is not at hand."""
    return (
        "import resource, sys\n" + prelude + "from stiffcli.cli import main\n"
        "try:\n"
        f"    main({args!r}, prog_name='stiffcli')\n"
        "except SystemExit as end:\n"
        "    assert not end.code, end.code\n"
        "try:\n"
        "    hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM:')][0].split()[1]\n"
        "except OSError:\n"
        "    hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "print(hwm)\n"
    )
