"""The one decompression of the raw readers, and their one error."""

from __future__ import annotations

import bz2

import pytest

from stiffcli.io.messages.compression import decompress
from stiffcli.io.messages.errors import CorruptContainerError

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


@pytest.mark.parametrize("name", ["none", "bz2"])
def test_a_chunk_of_another_size(name):
    with pytest.raises(CorruptContainerError, match=f"decompresses to {len(DATA)} bytes, its header says 7"):
        decompress(name, memoryview(_compress(CODECS[name] or "")), 7, codecs=CODECS)


def test_the_container_error_carries_truncated():
    assert CorruptContainerError("it ends inside a record", truncated=True).truncated is True
    err = CorruptContainerError("a CRC does not match")
    assert err.truncated is False and str(err) == "a CRC does not match"
