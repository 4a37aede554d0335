"""train-anne's model file: its target is checked before any run is read, it is written whole
(mode 0666 & ~umask) or not at all, and a training that cannot be written is kept aside."""

from __future__ import annotations

import errno
import os
import pathlib
import stat
import tempfile

import pytest

from stiffcli.estimators.anne import AnneModel
from stiffcli.sim.suites import write_anne_suite
from tests.cli_helpers import error_after_progress, invoke, ok, one_line_error

pytest.importorskip("torch")

SMALL = ("--samples-per-run", "20", "--hidden", "2", "--max-epochs", "2", "--seed", "3")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite") / "anne"
    write_anne_suite(out, k_t=(400.0, 800.0), k_s=(300.0, 700.0), test_k_sn=(), test_k_s=(), duration=0.5)
    return out / "train"


@pytest.fixture
def no_training(monkeypatch):
    """Reading the runs or training fails the test: the target must be refused before."""

    def boom(*args, **kwargs):
        raise AssertionError("the runs were read although the model file cannot be written")

    monkeypatch.setattr("stiffcli.app.train.build_datasets", boom)
    monkeypatch.setattr("stiffcli.app.train.train_bank", boom)


def _listing(folder: pathlib.Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_folder_as_the_model_is_refused_before_training_even_with_force(runs, tmp_path, no_training):
    target = tmp_path / "models"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    line = one_line_error(invoke("train-anne", runs, "-o", target, "--force", *SMALL), f"{target} is a folder")
    assert f"e.g. {target / 'anne.pt'}" in line
    assert _listing(target) == ["keep.txt"] and _listing(tmp_path) == ["models"]


def test_a_device_or_pipe_as_the_model_is_refused_even_with_force(runs, tmp_path, no_training):
    fifo = tmp_path / "model.pt"
    os.mkfifo(fifo)
    one_line_error(invoke("train-anne", runs, "-o", fifo, "--force", *SMALL), "is not a regular file")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and _listing(tmp_path) == ["model.pt"]


def test_a_model_under_a_file_is_refused_before_training(runs, tmp_path, no_training):
    (tmp_path / "notes").write_text("x")
    one_line_error(
        invoke("train-anne", runs, "-o", tmp_path / "notes" / "sub" / "m.pt", *SMALL),
        f"{tmp_path / 'notes'} is a file, not a folder",
    )
    assert _listing(tmp_path) == ["notes"]


def test_a_folder_that_cannot_be_written_is_refused_before_training(runs, tmp_path, no_training, monkeypatch):
    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

    monkeypatch.setattr("stiffcli.io.atomic.tempfile.mkstemp", denied)
    monkeypatch.setattr("stiffcli.io.atomic.tempfile.mkdtemp", denied)
    target = tmp_path / "new" / "deeper" / "m.pt"
    one_line_error(invoke("train-anne", runs, "-o", target, *SMALL), f"cannot write {target}: Permission denied")
    assert _listing(tmp_path) == []  # the folders made for it are gone again


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_read_only_folder_is_refused_before_training(runs, tmp_path, no_training):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        one_line_error(invoke("train-anne", runs, "-o", folder / "m.pt", *SMALL), "Permission denied")
        assert _listing(folder) == []
    finally:
        folder.chmod(0o700)


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_the_model_file_is_mode_0644_under_umask_022_like_every_output(runs, tmp_path, umask_022):
    model = tmp_path / "m.pt"
    ok(invoke("train-anne", runs, "-o", model, *SMALL))
    assert stat.S_IMODE(model.stat().st_mode) == 0o644
    assert _listing(tmp_path) == ["m.pt"] and AnneModel.load(model).k_t.tolist() == [400.0, 800.0]


def _full_disk_in(folder: pathlib.Path, monkeypatch) -> None:
    """Writing a file into ``folder`` (or its staging folders) fails as on a full disk."""
    real = pathlib.Path.write_bytes

    def write_bytes(self, data):
        if folder in self.parents:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, data)

    monkeypatch.setattr(pathlib.Path, "write_bytes", write_bytes)


def test_a_full_disk_after_training_keeps_the_old_model_and_the_training_aside(runs, tmp_path, monkeypatch):
    reference = tmp_path / "reference.pt"
    ok(invoke("train-anne", runs, "-o", reference, *SMALL))
    out_dir, aside = tmp_path / "out", tmp_path / "system-tmp"
    out_dir.mkdir()
    aside.mkdir()
    (out_dir / "m.pt").write_bytes(b"old model")
    monkeypatch.setattr(tempfile, "tempdir", str(aside))
    _full_disk_in(out_dir, monkeypatch)
    line = error_after_progress(  # after the lines of the runs read and the epochs
        invoke("train-anne", runs, "-o", out_dir / "m.pt", "--force", *SMALL),
        f"cannot write {out_dir / 'm.pt'}: No space left on device",
        "the trained model was saved to",
    )
    assert _listing(out_dir) == ["m.pt"] and (out_dir / "m.pt").read_bytes() == b"old model"
    (kept,) = aside.glob("stiffcli-anne-*")  # torch may keep a cache folder in the temporary folder too
    assert str(kept) in line and kept.name.startswith("stiffcli-anne-") and kept.suffix == ".pt"
    assert kept.read_bytes() == reference.read_bytes()  # the training is not lost


def test_a_full_disk_everywhere_says_the_training_could_not_be_kept_and_leaves_nothing(runs, tmp_path, monkeypatch):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    real_mkstemp = tempfile.mkstemp

    def full_tmpdir(*args, dir=None, **kwargs):  # the system's temporary folder is full too
        if dir is None:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_mkstemp(*args, dir=dir, **kwargs)

    # not tempfile.tempdir = a missing folder: torch's first import makes its cache folder there
    monkeypatch.setattr(tempfile, "mkstemp", full_tmpdir)
    _full_disk_in(out_dir, monkeypatch)
    error_after_progress(
        invoke("train-anne", runs, "-o", out_dir / "m.pt", *SMALL), "No space left on device", "could not be saved"
    )
    assert _listing(out_dir) == [] and _listing(tmp_path) == ["out"]


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--lags", "0", "--lags must be a whole number in [1, 1000], got 0"),
        ("--lags", "1001", "--lags must be a whole number in [1, 1000], got 1001"),
        ("--stride", "0", "--stride must be a whole number in [1, 10000], got 0"),
        ("--hidden", "100000000", "--hidden must be a whole number in [1, 10000], got 100000000"),
        ("--samples-per-run", "0", "--samples-per-run must be a whole number in [1, 1000000], got 0"),
        ("--max-epochs", "10000000", "--max-epochs must be a whole number in [1, 100000]"),
        ("--members", "0", "--members must be a whole number in [1, 100], got 0"),
    ],
)
def test_training_options_beyond_what_a_model_file_may_hold_are_refused_before_training(
    runs, tmp_path, no_training, option, value, message
):
    one_line_error(invoke("train-anne", runs, "-o", tmp_path / "m.pt", *SMALL, option, value), message)
    assert _listing(tmp_path) == []
