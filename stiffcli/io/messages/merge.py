"""The one time merge of the message logs: the messages of a topic by stamp, ties in file order."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stiffcli.io.messages.payloads import Payloads

__all__ = ["in_time_order", "merge_parts", "time_order"]


def time_order(stamps: np.ndarray, order: np.ndarray | None = None) -> np.ndarray | None:
    """The permutation that sorts messages by ``stamps``, ties by ``order`` (their place in the file;
    without it, the order given), as rosbags merges its indexes and the mcap library its heap. None
    when they are in that order already."""
    if stamps.size < 2:
        return None
    if order is None:
        return np.argsort(stamps, kind="stable") if (np.diff(stamps) < 0).any() else None
    if (np.diff(stamps) < 0).any() or (np.diff(order) < 0).any():
        return np.lexsort((order, stamps))
    return None


def in_time_order(stamps: np.ndarray, order: np.ndarray, payloads: Payloads) -> tuple[np.ndarray, Payloads]:
    """The messages (``stamps``, ``payloads``) in time order, ties in file ``order``. Input already in
    that order comes back as it is (the same objects)."""
    perm = time_order(stamps, order)
    if perm is None:
        return stamps, payloads
    return stamps[perm], payloads.take(perm)


def merge_parts(parts: Sequence[tuple[np.ndarray, np.ndarray, Payloads]]) -> tuple[np.ndarray, Payloads]:
    """Several channels or connections of one topic, each as (stamps, file order, payloads), merged."""
    if not parts:
        return np.zeros(0, dtype=np.int64), Payloads.concat([])
    stamps = np.concatenate([p[0] for p in parts])
    order = np.concatenate([p[1] for p in parts])
    return in_time_order(stamps, order, Payloads.concat([p[2] for p in parts]))
