"""Outputs appear whole or not at all, and as ordinary files."""

from __future__ import annotations

import os
import stat

import pytest

from stiffcli.errors import OutputError
from stiffcli.io.atomic import check_output_dir, staged_dir, write_files_atomically


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _tree(root):
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


class BodyError(Exception):
    pass


def test_staged_dir_moves_files_into_a_new_folder(tmp_path, umask_022):
    out = tmp_path / "out"
    with staged_dir(out, force=False) as tmp:
        assert tmp.parent == tmp_path and tmp != out
        assert not out.exists()  # nothing visible until the body is done
        (tmp / "a.txt").write_text("alpha")
        (tmp / "b.txt").write_text("beta")
    assert _tree(tmp_path) == {"out": None, "out/a.txt": b"alpha", "out/b.txt": b"beta"}
    assert stat.S_IMODE(out.stat().st_mode) == 0o755  # not mkdtemp's private 0700
    for name in ("a.txt", "b.txt"):
        assert (out / name).stat().st_mode & 0o044 != 0


def test_staged_dir_leaves_nothing_when_the_body_raises(tmp_path):
    (tmp_path / "other").write_text("keep")
    before = _tree(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(BodyError):
        with staged_dir(out, force=False) as tmp:
            (tmp / "half.txt").write_text("half")
            raise BodyError
    assert not out.exists()
    assert _tree(tmp_path) == before  # no temporary folder left beside it


def test_staged_dir_keeps_existing_folder_as_it_was_when_the_body_raises(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "estimates.csv").write_text("old")
    before = _tree(tmp_path)
    with pytest.raises(BodyError):
        with staged_dir(out, force=True) as tmp:
            (tmp / "estimates.csv").write_text("new")
            raise BodyError
    assert _tree(tmp_path) == before


def test_staged_dir_refuses_non_empty_folder_without_force(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "estimates.csv").write_text("old")
    before = _tree(tmp_path)
    entered = False
    with pytest.raises(OutputError, match=r"output folder .*out is not empty; pass --force") as info:
        with staged_dir(out, force=False):
            entered = True
    assert isinstance(info.value, OSError)
    assert not entered
    assert _tree(tmp_path) == before


def test_staged_dir_overwrites_with_force(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "estimates.csv").write_text("old")
    with staged_dir(out, force=True) as tmp:
        (tmp / "estimates.csv").write_text("new")
        (tmp / "summary.json").write_text("{}")
    assert (out / "estimates.csv").read_text() == "new"
    assert (out / "summary.json").read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_staged_dir_accepts_an_empty_existing_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with staged_dir(out, force=False) as tmp:
        (tmp / "x").write_text("1")
    assert (out / "x").read_text() == "1"


def test_staged_dir_creates_missing_parents(tmp_path):
    out = tmp_path / "a" / "b" / "out"
    with staged_dir(out, force=False) as tmp:
        (tmp / "x").write_text("1")
    assert (out / "x").read_text() == "1"
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]


def test_check_output_dir_rejects_a_file(tmp_path):
    target = tmp_path / "out"
    target.write_text("a file")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        check_output_dir(target, force=True)


def test_check_output_dir_accepts_missing_and_empty(tmp_path):
    check_output_dir(tmp_path / "missing", force=False)
    check_output_dir(tmp_path, force=False)
    assert list(tmp_path.iterdir()) == []  # checking creates nothing


def test_write_files_atomically_writes_ordinary_files(tmp_path, umask_022):
    files = {tmp_path / "run.csv": "t\n0.0\n", tmp_path / "sub" / "run.toml": "[model]\n"}
    write_files_atomically(files, force=False)
    for path, text in files.items():
        assert path.read_text() == text
        mode = stat.S_IMODE(path.stat().st_mode)
        assert mode & 0o044 != 0  # not mkstemp's 0600
        assert mode == 0o644
    assert _tree(tmp_path) == {"run.csv": b"t\n0.0\n", "sub": None, "sub/run.toml": b"[model]\n"}


def test_write_files_atomically_follows_the_umask(tmp_path):
    old = os.umask(0o077)
    try:
        write_files_atomically({tmp_path / "private.csv": "x"}, force=False)
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "private.csv").stat().st_mode) == 0o600


def test_write_files_atomically_refuses_existing_files_without_force(tmp_path):
    (tmp_path / "run.toml").write_text("old")
    files = {tmp_path / "run.csv": "new csv", tmp_path / "run.toml": "new toml"}
    with pytest.raises(OutputError, match=r"run\.toml exists; pass --force"):
        write_files_atomically(files, force=False)
    # nothing written, not even the file that did not exist yet
    assert _tree(tmp_path) == {"run.toml": b"old"}


def test_write_files_atomically_overwrites_with_force(tmp_path):
    (tmp_path / "run.csv").write_text("old")
    write_files_atomically({tmp_path / "run.csv": "new"}, force=True)
    assert _tree(tmp_path) == {"run.csv": b"new"}


def test_write_files_atomically_cleans_up_when_it_cannot_write(tmp_path):
    blocker = tmp_path / "run.csv"
    blocker.mkdir()  # a folder where the file should go: os.replace fails
    (blocker / "inside").write_text("x")
    with pytest.raises(OutputError, match="cannot write"):
        write_files_atomically({blocker: "text"}, force=True)
    assert _tree(tmp_path) == {"run.csv": None, "run.csv/inside": b"x"}  # no temporary file left


def test_staged_dir_removes_missing_parents_it_made_when_the_body_raises(tmp_path):
    out = tmp_path / "a" / "b" / "out"
    with pytest.raises(BodyError):
        with staged_dir(out, force=False) as tmp:
            assert tmp.parent == tmp_path / "a" / "b"
            raise BodyError
    assert list(tmp_path.iterdir()) == []


def test_staged_dir_with_force_drops_owned_outputs_it_did_not_write(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "stiffness.png").write_text("old picture")
    (out / "estimates.csv").write_text("old")
    (out / "notes.txt").write_text("the user's")
    with staged_dir(out, force=True, owned=("estimates.csv", "stiffness.png")) as tmp:
        (tmp / "estimates.csv").write_text("new")
    assert _tree(out) == {"estimates.csv": b"new", "notes.txt": b"the user's"}


def test_staged_dir_with_force_replaces_folders_whole(tmp_path):
    out = tmp_path / "out"
    (out / "train").mkdir(parents=True)
    (out / "train" / "stale.csv").write_text("old run")
    (out / "test").write_text("a file where a folder goes")
    (out / "gone").mkdir()
    (out / "gone" / "x.csv").write_text("old")
    (out / "notes.txt").write_text("the user's")
    with staged_dir(out, force=True, owned=("train", "test", "gone")) as tmp:
        (tmp / "train").mkdir()
        (tmp / "train" / "new.csv").write_text("new run")
        (tmp / "test").mkdir()
    assert _tree(out) == {"notes.txt": b"the user's", "test": None, "train": None, "train/new.csv": b"new run"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_staged_dir_puts_folders_back_when_a_move_fails(tmp_path, monkeypatch):
    out = tmp_path / "out"
    (out / "a").mkdir(parents=True)
    (out / "a" / "old.csv").write_text("old a")
    (out / "b").mkdir()
    (out / "b" / "old.csv").write_text("old b")
    before = _tree(tmp_path)
    real_replace = os.replace

    def failing_replace(src, dst):
        if os.path.basename(dst) == "b":
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OutputError, match="No space left"):
        with staged_dir(out, force=True) as tmp:
            for name in ("a", "b"):
                (tmp / name).mkdir()
                (tmp / name / "new.csv").write_text("new")
    monkeypatch.undo()
    assert _tree(tmp_path) == before
