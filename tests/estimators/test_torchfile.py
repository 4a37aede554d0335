"""Reading torch.save files without PyTorch: the same arrays as torch.load, and no code from the file."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import zipfile
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest

from stiffcli.errors import ModelFileError
from stiffcli.estimators import torchfile
from stiffcli.estimators.anne import AnneModel
from tests.anne_models import tiny_anne_model

torch = pytest.importorskip("torch")

REPO = Path(__file__).resolve().parents[2]


def _same(ours, theirs) -> None:
    """``ours`` (numpy leaves) equals ``theirs`` (torch.load's result, tensor leaves)."""
    if isinstance(theirs, torch.Tensor):
        assert isinstance(ours, np.ndarray) and ours.flags.c_contiguous
        expected = theirs.numpy()
        assert ours.dtype == expected.dtype and ours.shape == expected.shape
        assert np.array_equal(ours, expected, equal_nan=True)
    elif isinstance(theirs, dict):
        assert isinstance(ours, dict) and list(ours) == list(theirs)
        for key in theirs:
            _same(ours[key], theirs[key])
    elif isinstance(theirs, list | tuple):
        assert type(ours) is type(theirs) and len(ours) == len(theirs)
        for a, b in zip(ours, theirs, strict=True):
            _same(a, b)
    else:
        assert ours == theirs


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_anne_model_file_reads_as_torch_load_reads_it(tmp_path, seed):
    path = tmp_path / "m.pt"
    tiny_anne_model(seed=seed, hidden=2 + seed, lags=3 + seed).save(path)
    _same(torchfile.load(path), torch.load(path, map_location="cpu", weights_only=True))


def test_views_offsets_dtypes_and_shared_storages_read_as_torch_load_reads_them(tmp_path):
    base = torch.arange(24, dtype=torch.float64).reshape(4, 6)
    obj = {
        "meta": "text",
        "tensors": {
            "t": base.t(),  # transposed: strides (1, 6)
            "slice": base[1:, 2:5],  # an offset into a shared storage
            "step": base[:, ::2],
            "scalar": torch.tensor(3.5, dtype=torch.float64),
            "empty": torch.zeros((0, 3), dtype=torch.float64),
            "f32": torch.linspace(-1, 1, 7, dtype=torch.float32),
            "i64": torch.arange(5),
            "special": torch.tensor([np.nan, np.inf, -0.0, 5e-324], dtype=torch.float64),
        },
        "list": [1, 2.5, "x", None, True],
    }
    path = tmp_path / "views.pt"
    torch.save(obj, path)
    _same(torchfile.load(path), torch.load(path, map_location="cpu", weights_only=True))


def test_an_ordered_dict_of_tensors_reads_as_torch_load_reads_it(tmp_path):
    path = tmp_path / "state.pt"
    torch.save(torch.nn.Linear(3, 2).double().state_dict(), path)
    ours = torchfile.load(path)
    assert isinstance(ours, OrderedDict)
    _same(ours, torch.load(path, weights_only=True))


def test_the_model_loads_the_same_numbers_as_through_torch(tmp_path):
    model = tiny_anne_model(seed=3)
    path = tmp_path / "m.pt"
    model.save(path)
    back = AnneModel.load(path)
    data = torch.load(path, weights_only=True)
    assert json.loads(data["meta"])["format"] == "stiffcli-anne"
    for j, net in enumerate(back.networks):
        for key in ("W1", "b1", "W2", "x_mean", "x_std"):
            np.testing.assert_array_equal(getattr(net, key), data["tensors"][f"{j}.{key}"].numpy())
            np.testing.assert_array_equal(getattr(net, key), getattr(model.networks[j], key))


# --- files that must not run code ------------------------------------------------------------------


class _Payload:
    """Unpickling this with the standard unpickler would create ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _torch_zip(path: Path, pickled: bytes, extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("archive/data.pkl", pickled)
        archive.writestr("archive/byteorder", b"little")
        archive.writestr("archive/version", b"3\n")
        for name, data in (extra or {}).items():
            archive.writestr(f"archive/{name}", data)
    return path


def _malicious_pickles(marker: Path) -> dict[str, bytes]:
    touch = ("CALL", _Global("builtins", "eval"), (f"__import__('pathlib').Path({str(marker)!r}).touch()",))
    system = ("CALL", _Global("os", "system"), (f"touch {marker}",))
    return {
        "reduce": pickle.dumps({"meta": _Payload(marker), "tensors": {}}, protocol=2),  # getattr(Path, "touch")
        "eval": _pickle({"meta": touch, "tensors": {}}),
        "system": _pickle({"meta": system, "tensors": {}}),
        # a whitelisted name on another module, as a tensor's rebuild function
        "spoofed": _pickle({"meta": "{}", "tensors": {"0.W1": ("CALL", _Global("os", "_rebuild_tensor_v2"), ())}}),
        # a storage type torch has but the reader does not admit
        "storage": _rebuild_pickle(("storage", _Global("torch", "UntypedStorage"), "0", "cpu", 4), 0, (1,), (1,)),
        # the rebuild function itself, given a callable instead of a storage
        "callable": _pickle(("CALL", REBUILD, (_Global("os", "system"), 0, (1,), (1,), False, HOOKS))),
    }


@pytest.mark.parametrize("case", ["reduce", "eval", "system", "spoofed", "storage", "callable"])
def test_a_pickle_naming_any_other_global_is_refused_without_running_it(tmp_path, case):
    marker = tmp_path / "ran"
    path = _torch_zip(tmp_path / "evil.pt", _malicious_pickles(marker)[case])
    with pytest.raises(torchfile.UnsafeFileError, match="refused global"):
        torchfile.load(path)
    with pytest.raises(ModelFileError, match="is not a stiffcli ANNE model and was not loaded: it refers to"):
        AnneModel.load(path)
    assert not marker.exists()


class _Global:
    """The pickle's GLOBAL opcode: a reference to ``module.name``, whatever this process has."""

    def __init__(self, module: str, name: str) -> None:
        self.module, self.name = module, name


class _Persistent:
    """The BINPERSID opcode: the persistent id ``pid`` (torch's storage references)."""

    def __init__(self, pid: tuple) -> None:
        self.pid = pid


def _opcodes(obj) -> bytes:
    """Protocol-2 opcodes for ``obj``, written by hand so a test can name globals it cannot import."""
    if isinstance(obj, _Global):
        return b"c%s\n%s\n" % (obj.module.encode(), obj.name.encode())
    if isinstance(obj, _Persistent):
        return _opcodes(obj.pid) + b"Q"
    if obj is None:
        return b"N"
    if isinstance(obj, bool):
        return b"\x88" if obj else b"\x89"
    if isinstance(obj, int):
        return b"J" + obj.to_bytes(4, "little", signed=True)
    if isinstance(obj, str):
        data = obj.encode()
        return b"X" + len(data).to_bytes(4, "little") + data
    if isinstance(obj, tuple) and obj and obj[0] == "CALL":  # ("CALL", callable, args): REDUCE
        return _opcodes(obj[1]) + _opcodes(tuple(obj[2])) + b"R"
    if isinstance(obj, tuple):
        return b"(" + b"".join(map(_opcodes, obj)) + b"t"
    if isinstance(obj, dict):
        return b"}(" + b"".join(_opcodes(k) + _opcodes(v) for k, v in obj.items()) + b"u"
    raise TypeError(obj)


def _pickle(obj) -> bytes:
    return b"\x80\x02" + _opcodes(obj) + b"."


REBUILD = _Global("torch._utils", "_rebuild_tensor_v2")
HOOKS = ("CALL", _Global("collections", "OrderedDict"), ())


def _rebuild_pickle(pid: tuple, offset: int, size: tuple, stride: tuple) -> bytes:
    """{"meta": "{}", "tensors": {"0.W1": _rebuild_tensor_v2(<pid>, offset, size, stride, False, OrderedDict())}}"""
    tensor = ("CALL", REBUILD, (_Persistent(pid), offset, size, stride, False, HOOKS))
    return _pickle({"meta": "{}", "tensors": {"0.W1": tensor}})


@pytest.mark.parametrize(
    ("pid", "offset", "size", "stride", "message"),
    [
        (("storage", _Global("torch", "DoubleStorage"), "0", "cpu", 4), 0, (2, 3), (3, 1), "beyond its storage"),
        (("storage", _Global("torch", "DoubleStorage"), "0", "cpu", 4), 3, (2,), (1,), "beyond its storage"),
        (("storage", _Global("torch", "DoubleStorage"), "0", "cpu", 4), -1, (2,), (1,), "invalid view"),
        (("storage", _Global("torch", "DoubleStorage"), "0", "cpu", 99), 0, (2,), (1,), "shorter than"),
        (("storage", _Global("torch", "DoubleStorage"), "9", "cpu", 4), 0, (2,), (1,), "not in the file"),
        (("module", _Global("torch", "DoubleStorage"), "0", "cpu", 4), 0, (2,), (1,), "refused persistent id"),
        (("storage", "DoubleStorage", "0", "cpu", 4), 0, (2,), (1,), "refused persistent id"),
    ],
)
def test_a_tensor_that_does_not_fit_its_storage_is_refused(tmp_path, pid, offset, size, stride, message):
    path = _torch_zip(
        tmp_path / "bad.pt", _rebuild_pickle(pid, offset, size, stride), {"data/0": np.arange(4.0).tobytes()}
    )
    with pytest.raises(torchfile.UnsafeFileError, match=message):
        torchfile.load(path)
    with pytest.raises(ModelFileError, match="is not a readable stiffcli ANNE model"):
        AnneModel.load(path)


def test_a_well_formed_handmade_file_reads(tmp_path):
    """The hand-made pickles above are valid torch files when they fit: torch.load agrees."""
    pid = ("storage", _Global("torch", "DoubleStorage"), "0", "cpu", 4)
    path = _torch_zip(tmp_path / "ok.pt", _rebuild_pickle(pid, 1, (3,), (1,)), {"data/0": np.arange(4.0).tobytes()})
    np.testing.assert_array_equal(torchfile.load(path)["tensors"]["0.W1"], [1.0, 2.0, 3.0])
    _same(torchfile.load(path), torch.load(path, weights_only=True))


def test_a_file_that_is_not_a_torch_archive_is_refused(tmp_path):
    path = tmp_path / "x.pt"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("a/b/data.pkl", pickle.dumps({}))
    with pytest.raises(torchfile.UnsafeFileError, match="no single"):
        torchfile.load(path)


# --- without PyTorch ------------------------------------------------------------------------------

NO_TORCH = """
import sys
sys.modules["torch"] = None  # `import torch` now raises ImportError, as when it is not installed
from stiffcli.cli import main
sys.argv = ["stiffcli", *sys.argv[1:]]
main()
"""


def _without_torch(*args: object, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", NO_TORCH, *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        timeout=300,
    )


def test_estimate_with_anne_runs_without_torch_and_gives_the_same_numbers(tmp_path):
    model = tmp_path / "m.pt"
    tiny_anne_model(lags=9, hidden=3, stride=1).save(model)
    log = REPO / "sample_logs" / "under_ks2000_ksn1000.csv"
    out_without, out_with = tmp_path / "without", tmp_path / "with"
    result = _without_torch("estimate", log, "-e", "anne", "--model", model, "-o", out_without, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "torch" not in result.stderr
    from tests.cli_helpers import invoke, ok

    ok(invoke("estimate", log, "-e", "anne", "--model", model, "-o", out_with))
    files = sorted(p.relative_to(out_with) for p in out_with.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(out_without) for p in out_without.rglob("*") if p.is_file())
    for name in files:
        assert (out_with / name).read_bytes() == (out_without / name).read_bytes(), name


def test_train_anne_without_torch_is_one_error_line_naming_the_extra(tmp_path):
    result = _without_torch("train-anne", REPO / "sample_logs", "-o", tmp_path / "m.pt", cwd=tmp_path)
    assert result.returncode == 1, (result.stdout, result.stderr)
    assert result.stderr.splitlines() == ["Error: train-anne needs PyTorch: pip install 'stiffcli[anne]'"]
    assert "Traceback" not in result.stdout + result.stderr
    assert not (tmp_path / "m.pt").exists()
