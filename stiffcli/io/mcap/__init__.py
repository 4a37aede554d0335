"""MCAP files: the reader, the raw chunk scanner and the writer."""

from stiffcli.io.mcap.reader import METADATA_KEY, METADATA_NAME, read_mcap

__all__ = ["METADATA_KEY", "METADATA_NAME", "read_mcap"]
