"""The raw MCAP scanner's errors: one container error, ``truncated`` when the file ends inside a record."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.io.mcap.raw import scan_mcap
from stiffcli.io.messages.errors import CorruptContainerError
from tests.message_logs import ROS2, T0_NS, TS_NS, float64, write_mcap


@pytest.fixture
def mcap_bytes(tmp_path):
    topics = {"/u": ("std_msgs/msg/Float64", [(T0_NS + k * TS_NS, float64(ROS2, k)) for k in range(50)])}
    return write_mcap(tmp_path / "run.mcap", topics, compress=False).read_bytes()


def test_whole_file_scans(mcap_bytes):
    scan = scan_mcap(mcap_bytes, {"/u"})
    (cid,) = scan.payloads
    assert len(scan.payloads[cid]) == 50 and scan.log_ns[cid].tolist() == [T0_NS + k * TS_NS for k in range(50)]


def test_a_cut_file_is_truncated(mcap_bytes):
    with pytest.raises(CorruptContainerError) as info:
        scan_mcap(mcap_bytes[: len(mcap_bytes) // 2], {"/u"})
    assert info.value.truncated is True


def test_a_wrong_magic_is_corrupt_not_truncated(mcap_bytes):
    with pytest.raises(CorruptContainerError, match="MCAP magic") as info:
        scan_mcap(b"\x00" + mcap_bytes[1:], {"/u"})
    assert info.value.truncated is False


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_a_chunk_larger_than_a_piece_is_walked_in_pieces_and_loses_nothing(tmp_path, compression):
    """40 MB chunks (above the 16 MiB pieces): messages of many sizes, some cut by a piece's end,
    one larger than a piece; every payload and time as the mcap library reads them."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    from stiffcli.io.mcap import raw

    rng = np.random.default_rng(3)
    sizes = [*rng.integers(1, 200_000, 400).tolist(), 20 << 20, *rng.integers(1, 200_000, 100).tolist()]
    assert sum(sizes) > 2 * raw._PIECE  # noqa: SLF001 (the test needs chunks that span pieces)
    path = tmp_path / "big.mcap"
    with open(path, "wb") as fh:
        writer = Writer(fh, chunk_size=40 << 20, compression=getattr(CompressionType, compression.upper()))
        writer.start(profile="", library="test")
        channel = writer.register_channel("/blob", "application/octet-stream", 0)
        for k, n in enumerate(sizes):
            writer.add_message(channel, log_time=k, publish_time=k, data=rng.bytes(n))
        writer.finish()
    with open(path, "rb") as fh:
        expected = [m.data for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
    scan = scan_mcap(path.read_bytes(), {"/blob"})
    (cid,) = scan.payloads
    assert [bytes(p) for p in scan.payloads[cid]] == expected
    assert scan.log_ns[cid].tolist() == list(range(len(sizes)))
