"""Outputs appear whole or not at all."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from stiffcli.errors import OutputError

__all__ = [
    "check_output_dir",
    "check_output_file",
    "reserved_file",
    "save_aside",
    "staged_dir",
    "write_files_atomically",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output_dir(outdir: Path, *, force: bool, owned: tuple[str, ...] = (), inputs: Sequence[Path] = ()) -> None:
    """Raise OutputError if ``outdir`` is a file, or a non-empty folder and ``force`` is False, or
    if one of the files it would write (``owned``) is one of the ``inputs``: an output never
    replaces an input, even with ``force``."""
    sources = {p.resolve() for p in inputs}
    for name in owned:
        if (outdir / name).resolve() in sources:
            raise OutputError(
                f"{outdir / name} is an input log, and this command writes {name} there; "
                "outputs never replace an input: choose another folder with -o"
            )
    if outdir.exists() and not outdir.is_dir():
        raise OutputError(f"output path {outdir} is a file, not a folder; choose another with -o")
    if outdir.is_dir() and any(outdir.iterdir()) and not force:
        raise OutputError(f"output folder {outdir} is not empty; pass --force to overwrite or choose another with -o")


@contextlib.contextmanager
def staged_dir(outdir: Path, *, force: bool, owned: tuple[str, ...] = ()) -> Iterator[Path]:
    """Yield a temporary folder beside ``outdir``; on success its entries move into ``outdir``.

    Entries may be files or folders; a folder replaces the old entry of its name whole. Entries
    named in ``owned`` that the new run did not write are removed from ``outdir``, so a forced
    rerun never leaves a stale output beside fresh ones. On any exception the temporary folder, and
    any parent folder made for it, are removed and ``outdir`` is left as it was.
    """
    check_output_dir(outdir, force=force)
    missing_parents = [p for p in (outdir.parent, *outdir.parent.parents) if not p.exists()]
    parent = outdir.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.", dir=parent))
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; outputs are ordinary files
    except OSError as err:
        raise OutputError(f"cannot create output folder {outdir}: {err.strerror or err}") from err
    done = False
    try:
        yield tmp
        written = {item.name for item in tmp.iterdir()}
        if not outdir.exists():
            os.rename(tmp, outdir)
        else:
            _move_entries(tmp, outdir, drop=set(owned) - written)
        done = True
    except OutputError:
        raise  # already one line naming what could not be written
    except OSError as err:
        raise OutputError(f"cannot write into {outdir}: {err.strerror or err}") from err
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            for p in missing_parents:  # deepest first
                with contextlib.suppress(OSError):
                    p.rmdir()


def _move_entries(src: Path, outdir: Path, *, drop: set[str]) -> None:
    """Move every entry of ``src`` into ``outdir`` and remove the entries named in ``drop``.

    A file replaces a file in one step (os.replace). An old entry that is a folder, or that a
    folder replaces, is first set aside inside ``outdir`` (same file system) and deleted once all
    new entries are in place; if a move fails, the folders set aside are put back.
    """
    aside: Path | None = None
    moved: list[str] = []

    def set_aside(target: Path) -> None:
        nonlocal aside
        if aside is None:
            aside = Path(tempfile.mkdtemp(prefix=".old.", dir=outdir))
        os.rename(target, aside / target.name)
        moved.append(target.name)

    try:
        for item in sorted(src.iterdir()):
            target = outdir / item.name
            if target.is_dir() or (item.is_dir() and target.exists()):
                set_aside(target)
            os.replace(item, target)
        for name in sorted(drop):
            target = outdir / name
            if target.is_dir() and not target.is_symlink():
                set_aside(target)
            else:
                target.unlink(missing_ok=True)
    except OSError:
        if aside is not None:
            for name in moved:  # the new entry, if it got in, makes way for the old one
                target = outdir / name
                with contextlib.suppress(OSError):
                    if target.is_dir() and not target.is_symlink():
                        shutil.rmtree(target)
                    else:
                        target.unlink(missing_ok=True)
                    os.rename(aside / name, target)
            if not any(aside.iterdir()):  # everything put back
                aside.rmdir()
        raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)


def write_files_atomically(files: dict[Path, str], *, force: bool) -> None:
    """Write text files so that each appears whole; refuse to overwrite without ``force``."""
    for path in files:
        if path.exists() and not force:
            raise OutputError(f"{path} exists; pass --force to overwrite it")
    written: list[tuple[Path, Path]] = []
    try:
        for path, text in files.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
            written.append((Path(name), path))
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            os.chmod(name, 0o666 & ~_umask())
        for tmp, path in written:
            os.replace(tmp, path)
    except OSError as err:
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from err
    finally:
        for tmp, _ in written:
            if tmp.exists():
                tmp.unlink()


def check_output_file(path: Path, *, force: bool, folder: bool = False, example: str = "") -> None:
    """Raise OutputError unless ``path`` may be written as a new file (a folder with ``folder``):
    a folder where a file goes (or a file where a folder goes), a device, pipe or socket, or a
    parent that is a file are refused even with ``force``; an existing output without ``force``.
    ``example`` names a file the message suggests inside a folder given by mistake. ``path``
    itself is not touched."""
    if path.is_dir() and not folder:
        hint = f", e.g. {path / example}" if example else ""
        raise OutputError(f"{path} is a folder; name the file to write{hint}")
    if path.exists() and not (path.is_file() or path.is_dir()):
        raise OutputError(f"{path} is not a regular file (a device, pipe or socket); choose another path")
    if path.is_file() and folder:
        raise OutputError(f"{path} is a file, and this output is a folder; choose another path")
    if path.exists() and not force:
        raise OutputError(f"{path} exists; pass --force to overwrite it")
    ancestor = next((p for p in path.parents if p.exists()), None)
    if ancestor is not None and not ancestor.is_dir():
        raise OutputError(f"cannot write {path}: {ancestor} is a file, not a folder")


@contextlib.contextmanager
def reserved_file(path: Path, *, force: bool, example: str = "") -> Iterator[Path]:
    """Check that ``path`` can be written and hold an empty temporary file beside it (mode
    0666 & ~umask, as every output) while the ``with`` block makes the content: long work (a
    training) starts only once its output is known to be writable. The block writes into the
    yielded path; when it ends without an exception, that file replaces ``path`` in one step.
    On any exception the temporary file, and any folder made for it, are removed and ``path`` is
    left as it was.

    Raises:
        OutputError: see ``check_output_file``; the folder cannot be made or written into (before
            the block runs); the file cannot be moved into place.
    """
    check_output_file(path, force=force, example=example)
    missing = [p for p in (path.parent, *path.parent.parents) if not p.exists()]
    tmp: Path | None = None
    done = False
    try:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
            tmp = Path(name)
            os.close(fd)
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; outputs are ordinary files
        except OSError as err:
            raise OutputError(f"cannot write {path}: {err.strerror or err}") from err
        yield tmp
        try:
            os.replace(tmp, path)
        except OSError as err:
            raise OutputError(f"cannot write {path}: {err.strerror or err}") from err
        done = True
    finally:
        if tmp is not None and not done:
            tmp.unlink(missing_ok=True)
        if not done:
            for p in missing:  # deepest first
                with contextlib.suppress(OSError):
                    p.rmdir()


def save_aside(data: bytes, *, prefix: str, suffix: str) -> Path | None:
    """Write ``data`` to a new file in the system's temporary folder (``$TMPDIR``), mode
    0666 & ~umask: a place to keep work that could not be written where it was asked. Returns its
    path, or None (leaving nothing behind) if that fails too."""
    try:
        fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix)
    except OSError:
        return None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(name, 0o666 & ~_umask())
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(name)
        return None
    return Path(name)
