"""The one decompression of the raw readers, and their one error."""

from __future__ import annotations

import bz2
import tracemalloc

import pytest

from stiffcli.io.messages.compression import MAX_CHUNK_BYTES, ChunkReader, decompress
from stiffcli.io.messages.errors import CorruptContainerError
from tests.robustness.bombs import MB, compress

CODECS = {"": None, "none": None, "zstd": "zstd", "lz4": "lz4", "bz2": "bz2"}
DATA = b"stiffness " * 500


def _compress(codec: str) -> bytes:
    if codec == "zstd":
        import zstandard

        return zstandard.ZstdCompressor().compress(DATA)
    if codec == "lz4":
        import lz4.frame

        return lz4.frame.compress(DATA)
    if codec == "bz2":
        return bz2.compress(DATA)
    return DATA


@pytest.mark.parametrize("name", list(CODECS))
def test_round_trip(name):
    out = decompress(name, memoryview(_compress(CODECS[name] or "")), len(DATA), codecs=CODECS)
    assert bytes(out) == DATA


def test_uncompressed_data_is_not_copied():
    view = memoryview(DATA)
    assert decompress("", view, len(DATA), codecs=CODECS) is view


def test_an_unknown_compression_names_itself_and_what_is_supported():
    with pytest.raises(CorruptContainerError, match=r"^chunk compression 'brotli' is not supported \(only zstd\)$"):
        decompress("brotli", memoryview(DATA), len(DATA), codecs={"zstd": "zstd"}, only=" (only zstd)")


@pytest.mark.parametrize("name", ["zstd", "lz4", "bz2"])
def test_a_damaged_chunk(name):
    with pytest.raises(CorruptContainerError, match=f"^a {name} chunk does not decompress") as info:
        decompress(name, memoryview(b"\x00garbage" * 8), len(DATA), codecs=CODECS)
    assert info.value.truncated is False


def test_a_chunk_of_another_size():
    with pytest.raises(CorruptContainerError, match=f"decompresses to {len(DATA)} bytes, its header says 7"):
        decompress("none", memoryview(DATA), 7, codecs=CODECS)


@pytest.mark.parametrize("name", ["zstd", "lz4", "bz2"])
def test_a_chunk_shorter_than_its_header_says(name):
    with pytest.raises(CorruptContainerError, match=f"decompresses to {len(DATA)} bytes, its header says 9000"):
        decompress(name, memoryview(_compress(name)), 9000, codecs=CODECS)


@pytest.mark.parametrize("name", ["zstd", "lz4", "bz2"])
def test_a_header_that_understates_the_chunk_inflates_no_more_than_it_says(name):
    """64 MiB of zeros under a header that says 1000 bytes: refused after at most about 1000 bytes."""
    bomb = compress(name, 64 * MB)
    tracemalloc.start()
    try:
        with pytest.raises(CorruptContainerError, match="decompresses to more than the 1000 bytes its header says"):
            decompress(name, memoryview(bomb), 1000, codecs=CODECS)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 * MB, peak  # was the whole 64 MiB (lz4, bz2) before the bound


def test_a_declared_size_above_the_cap_is_refused_before_inflating():
    with pytest.raises(CorruptContainerError, match=f"declares {MAX_CHUNK_BYTES + 1} bytes uncompressed, more than"):
        ChunkReader("zstd", memoryview(b"not even zstd"), MAX_CHUNK_BYTES + 1, codecs=CODECS)
    assert MAX_CHUNK_BYTES == 1 << 30  # the bound docs/logs.md and docs/troubleshooting.md give


@pytest.mark.parametrize("name", ["zstd", "lz4", "bz2", "none"])
def test_a_chunk_read_in_pieces_is_the_chunk(name):
    reader = ChunkReader(name, memoryview(_compress(CODECS[name] or "")), len(DATA), codecs=CODECS)
    pieces = []
    while piece := bytes(reader.read(999)):
        pieces.append(piece)
    assert b"".join(pieces) == DATA and {len(p) for p in pieces[:-1]} == {999}


def test_the_container_error_carries_truncated():
    assert CorruptContainerError("it ends inside a record", truncated=True).truncated is True
    err = CorruptContainerError("a CRC does not match")
    assert err.truncated is False and str(err) == "a CRC does not match"
