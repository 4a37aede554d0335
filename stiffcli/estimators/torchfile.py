"""Read the tensors of a file written by ``torch.save`` without PyTorch, and without running code.

ANNE's model file is what ``torch.save`` writes (stiffcli train-anne needs PyTorch anyway), but
inference is numpy only, so ``estimate -e anne`` must not need PyTorch to read it. Since PyTorch
1.6 that file is a zip archive with one top-level folder ``<name>/`` holding

- ``<name>/data.pkl``: a pickle (protocol 2) of the saved object, in which each tensor is
  ``torch._utils._rebuild_tensor_v2(storage, offset, size, stride, requires_grad, hooks)`` and each
  storage a persistent id ``("storage", torch.DoubleStorage, key, location, numel)``;
- ``<name>/data/<key>``: the raw bytes of storage ``key`` (``numel`` elements);
- ``<name>/byteorder``: ``little`` or ``big`` (absent in old files: little).

:func:`load` unpickles ``data.pkl`` with a whitelist: the globals above, the storage types of the
dtypes in :data:`STORAGE_DTYPES` and ``collections.OrderedDict`` (the empty backward-hooks
argument). Any other global, any other persistent id, and any storage or view that does not fit
its bytes is refused with :class:`UnsafeFileError`, before anything from the file is called. Each
tensor comes back as a numpy array (a copy, C-contiguous, native byte order).
"""

from __future__ import annotations

import collections
import io
import pickle
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import zipfile

__all__ = ["STORAGE_DTYPES", "UnsafeFileError", "load"]

# the legacy storage class names torch.save writes, and the dtype of their elements
STORAGE_DTYPES: dict[str, np.dtype] = {
    "DoubleStorage": np.dtype("<f8"),
    "FloatStorage": np.dtype("<f4"),
    "LongStorage": np.dtype("<i8"),
    "IntStorage": np.dtype("<i4"),
}


class UnsafeFileError(pickle.UnpicklingError):
    """The file is not a plain torch tensor file: it names a global or a record it may not."""


class _Storage:
    """The class of one storage type, as the pickle names it (``torch.DoubleStorage``): a fresh
    marker per reference, so nothing a pickle does to it (BUILD) outlives the file."""

    def __init__(self, name: str) -> None:
        self.dtype = STORAGE_DTYPES[name]


class _Rebuild:
    """``torch._utils._rebuild_tensor_v2`` for the pickle: no ``__dict__`` and no slots, so a BUILD
    opcode cannot change it."""

    __slots__ = ()

    def __call__(self, *args: Any) -> np.ndarray:
        return _rebuild_tensor_v2(*args)


def _rebuild_tensor_v2(storage: Any, storage_offset: Any, size: Any, stride: Any, *_ignored: Any) -> np.ndarray:
    """``torch._utils._rebuild_tensor_v2`` as a numpy copy: the view ``size``/``stride`` (in
    elements) of ``storage`` from element ``storage_offset``. The other arguments (requires_grad,
    backward hooks, metadata) mean nothing to an array and are ignored."""
    if not (
        isinstance(storage, np.ndarray)
        and type(storage_offset) is int
        and isinstance(size, tuple)
        and isinstance(stride, tuple)
        and len(size) == len(stride)
        and all(type(v) is int and v >= 0 for v in (storage_offset, *size, *stride))
    ):
        raise UnsafeFileError("a tensor has an invalid view of its storage")
    if 0 in size:
        return np.empty(size, dtype=storage.dtype)
    last = storage_offset + sum((n - 1) * s for n, s in zip(size, stride, strict=True))
    if last >= storage.shape[0]:
        raise UnsafeFileError("a tensor reaches beyond its storage")
    item = storage.dtype.itemsize
    view = np.lib.stride_tricks.as_strided(
        storage[storage_offset:], shape=size, strides=tuple(s * item for s in stride), writeable=False
    )
    return np.array(view, order="C")


_REBUILD = _Rebuild()


class _Unpickler(pickle.Unpickler):
    """Resolves only the whitelisted globals; storages come from the archive's data records."""

    def __init__(self, data: bytes, archive: zipfile.ZipFile, prefix: str, byteorder: str) -> None:
        super().__init__(io.BytesIO(data))
        self._archive = archive
        self._prefix = prefix
        self._byteorder = byteorder
        self._storages: dict[str, np.ndarray] = {}

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _REBUILD
        if (module, name) == ("collections", "OrderedDict"):  # a C type: its attributes are read-only
            return collections.OrderedDict
        if module == "torch" and name in STORAGE_DTYPES:
            return _Storage(name)
        raise UnsafeFileError(f"refused global {module!s:.40}.{name!s:.40}")

    def persistent_load(self, pid: Any) -> np.ndarray:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise UnsafeFileError(f"refused persistent id {pid!r:.80}")
        _, kind, key, _location, numel = pid
        if not (isinstance(kind, _Storage) and isinstance(key, str) and isinstance(numel, int) and numel >= 0):
            raise UnsafeFileError(f"refused persistent id {pid!r:.80}")
        if key not in self._storages:
            dtype = kind.dtype.newbyteorder("<" if self._byteorder == "little" else ">")
            try:
                raw = self._archive.read(f"{self._prefix}/data/{key}")
            except KeyError:
                raise UnsafeFileError(f"storage {key!r} is not in the file") from None
            if len(raw) < numel * dtype.itemsize:
                raise UnsafeFileError(f"storage {key!r} is shorter than its {numel} elements")
            values = np.frombuffer(raw, dtype=dtype, count=numel)
            self._storages[key] = values.astype(kind.dtype.newbyteorder("="))
        storage = self._storages[key]
        if storage.dtype != kind.dtype.newbyteorder("="):
            raise UnsafeFileError(f"storage {key!r} is read as two dtypes")
        return storage


def load(path: Path) -> Any:
    """The object ``torch.save`` wrote to ``path``, with numpy arrays for its tensors.

    Raises:
        zipfile.BadZipFile: not a zip archive (so not a torch file of PyTorch 1.6 or later).
        UnsafeFileError: the pickle names anything outside the whitelist, or the archive is not
            laid out as torch writes it.
        pickle.UnpicklingError, EOFError, ValueError: a damaged pickle.
    """
    import zipfile  # when a model file is read, not with the estimators

    with zipfile.ZipFile(path) as archive:
        pickles = [n for n in archive.namelist() if n.endswith("/data.pkl") and n.count("/") == 1]
        if len(pickles) != 1:
            raise UnsafeFileError("not a torch file: no single <name>/data.pkl record")
        prefix = pickles[0].split("/", 1)[0]
        try:
            byteorder = archive.read(f"{prefix}/byteorder").decode("ascii").strip()
        except KeyError:
            byteorder = "little"
        if byteorder not in ("little", "big"):
            raise UnsafeFileError(f"unknown byte order {byteorder!r:.20}")
        return _Unpickler(archive.read(pickles[0]), archive, prefix, byteorder).load()
