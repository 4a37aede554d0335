"""The one time merge of the message logs: by stamp, ties in file order."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.io.messages.merge import in_time_order, merge_parts, time_order
from stiffcli.io.messages.payloads import Payloads


def _payloads(*items: bytes) -> Payloads:
    return Payloads.from_list(list(items))


def test_sorted_input_comes_back_unchanged():
    stamps = np.array([1, 2, 2, 5], dtype=np.int64)
    order = np.array([0, 1, 2, 3], dtype=np.int64)
    payloads = _payloads(b"a", b"b", b"c", b"d")
    out_stamps, out_payloads = in_time_order(stamps, order, payloads)
    assert out_stamps is stamps and out_payloads is payloads
    assert time_order(stamps, order) is None and time_order(stamps) is None


def test_ties_keep_file_order():
    stamps = np.array([5, 3, 3, 1, 3], dtype=np.int64)
    order = np.array([0, 4, 2, 1, 3], dtype=np.int64)  # the place of each message in the file
    payloads = _payloads(b"p0", b"p4", b"p2", b"p1", b"p3")
    out_stamps, out_payloads = in_time_order(stamps, order, payloads)
    assert out_stamps.tolist() == [1, 3, 3, 3, 5]
    assert list(out_payloads) == [b"p1", b"p2", b"p3", b"p4", b"p0"]


def test_stamps_in_order_but_file_order_not_is_reordered():
    """Equal stamps from two channels: the file order decides, even when the stamps look sorted."""
    stamps = np.array([7, 7, 7], dtype=np.int64)
    order = np.array([2, 0, 1], dtype=np.int64)
    _, out = in_time_order(stamps, order, _payloads(b"c", b"a", b"b"))
    assert list(out) == [b"a", b"b", b"c"]


def test_without_file_order_ties_keep_the_given_order():
    stamps = np.array([2, 1, 2, 1], dtype=np.int64)
    assert time_order(stamps).tolist() == [1, 3, 0, 2]


@pytest.mark.parametrize("n", [0, 1])
def test_short_input(n):
    stamps = np.arange(n, dtype=np.int64)
    assert time_order(stamps, stamps) is None


def test_merge_parts_merges_channels_by_stamp_then_file_order():
    a = (np.array([10, 30], dtype=np.int64), np.array([0, 3], dtype=np.int64), _payloads(b"a10", b"a30"))
    b = (np.array([10, 20], dtype=np.int64), np.array([1, 2], dtype=np.int64), _payloads(b"b10", b"b20"))
    stamps, payloads = merge_parts([b, a])  # parts in any order: the file order decides ties
    assert stamps.tolist() == [10, 10, 20, 30]
    assert list(payloads) == [b"a10", b"b10", b"b20", b"a30"]


def test_merge_parts_of_nothing_is_empty():
    stamps, payloads = merge_parts([])
    assert stamps.shape == (0,) and stamps.dtype == np.int64 and len(payloads) == 0


def test_merge_agrees_with_a_python_sort():
    rng = np.random.default_rng(5)
    stamps = rng.integers(0, 20, size=300).astype(np.int64)
    order = rng.permutation(300).astype(np.int64)
    payloads = Payloads.from_list([int(o).to_bytes(2, "little") for o in order])
    expected = sorted(zip(stamps.tolist(), order.tolist(), strict=True))
    out_stamps, out_payloads = in_time_order(stamps, order, payloads)
    assert out_stamps.tolist() == [s for s, _ in expected]
    assert [int.from_bytes(p, "little") for p in out_payloads] == [o for _, o in expected]
