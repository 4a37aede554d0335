"""Outputs appear whole or not at all, and a stop signal never leaves half of one.

Every output is made in a staging folder ``.NAME.XXXXXXXX`` beside it, with a marker
``.NAME.XXXXXXXX.pid`` naming this process and locked (``flock``) while it lives; the staging
folder of a run that died without cleaning up (SIGKILL, power loss) is removed by the next run
into the same output, but only when its marker is stiffcli's, from this host, unlocked, and its
process is gone. The final step (check that the output is still free, then rename) holds the lock
``.NAME.lock`` beside the output, so two runs into one output never both succeed without
``force``, nor mix their files with it. ``stop_on_signals`` turns SIGINT, SIGTERM and SIGHUP into
``Interrupted``, so that these clean-ups run; during a final step the signal waits for its end,
and then stops the command, unless that step was the command's last output (``ending``): a stop
is never reported over an output the command has just replaced.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType

from stiffcli.errors import OutputError
from stiffcli.io.urls import RemotePath

__all__ = [
    "STOP_SIGNALS",
    "Interrupted",
    "check_output_dir",
    "check_output_file",
    "reserved_file",
    "save_aside",
    "staged_dir",
    "staged_files",
    "stop_on_signals",
    "write_files_atomically",
]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(BaseException):
    """A stop signal arrived (see ``stop_on_signals``). Not an ``Exception``: only ``finally`` and
    context managers see it on its way out, so the clean-ups run and nothing takes it for an error."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


class _Stop:
    """The state of ``stop_on_signals``: whether a stop is under way, how deep in final steps the
    main thread is, and a signal that came during one."""

    stopping = False
    depth = 0
    pending: int | None = None


def _on_signal(signum: int, frame: FrameType | None) -> None:
    if _Stop.depth:  # in a final step: stop right after it
        _Stop.pending = _Stop.pending or signum
        return
    if _Stop.stopping:  # already stopping: let the clean-ups finish
        return
    _Stop.stopping = True
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within, SIGINT, SIGTERM and SIGHUP raise ``Interrupted`` in the main thread: once (the
    signals that follow while it unwinds are ignored), and during a final step of an output only
    after that step. A signal that is ignored on entry (``nohup``) stays ignored. Outside the main
    thread this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    for s, handler in old.items():
        if handler is not signal.SIG_IGN:
            signal.signal(s, _on_signal)
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        _Stop.stopping, _Stop.pending = False, None


@contextlib.contextmanager
def _signals_deferred(*, ending: bool = False) -> Iterator[None]:
    """A stop signal that arrives within waits until the end (a final step runs whole), and then
    stops the command; with ``ending`` (the step that ends the command's work) it is too late to:
    the output it put in place stands, and the command ends as it would have, the signals that
    follow ignored. A stopped command always leaves the earlier output of what it stopped."""
    _Stop.depth += 1
    done = False
    try:
        yield
        done = True
    finally:
        _Stop.depth -= 1
        if not _Stop.depth and _Stop.pending is not None:
            signum, _Stop.pending = _Stop.pending, None
            if not _Stop.stopping:
                _Stop.stopping = True
                if not (ending and done):
                    raise Interrupted(signum)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MARK = "stiffcli staging"
_MARKER_SUFFIX = ".pid"


class _Marker:
    """``<staging>.pid`` beside a staging folder: the process and host that own it, locked while
    the process lives (the kernel drops the lock when it dies, however it dies)."""

    def __init__(self, staging: Path) -> None:
        self.path = staging.with_name(staging.name + _MARKER_SUFFIX)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            with contextlib.suppress(OSError):  # a file system without locks: the pid must do
                fcntl.flock(self.fd, fcntl.LOCK_EX)
            os.write(self.fd, f"{_MARK}\npid {os.getpid()}\nhost {_host()}\n".encode())
        except BaseException:
            self.release()
            raise

    def release(self) -> None:
        with contextlib.suppress(OSError):
            self.path.unlink()
        with contextlib.suppress(OSError):
            os.close(self.fd)


def _remove_stale(target: Path) -> None:
    """Remove the staging folders of ``target`` that runs which died left beside it."""
    pattern = re.compile(re.escape(f".{target.name}.") + r"[a-z0-9_]{8}" + re.escape(_MARKER_SUFFIX))
    try:
        names = os.listdir(target.parent)
    except OSError:
        return
    for name in names:
        if pattern.fullmatch(name):
            _remove_if_stale(target.parent / name)


def _remove_if_stale(marker: Path) -> None:
    """Remove a marker and its staging folder if they are provably a dead run's: the marker is
    stiffcli's, of this host, nobody holds its lock and its pid is not running."""
    try:
        fd = os.open(marker, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return  # held: its run is alive
        if not _owner_is_gone(os.read(fd, 4096).decode("utf-8", "replace")):
            return
        staging = marker.with_name(marker.name.removesuffix(_MARKER_SUFFIX))
        if staging.is_dir() and not staging.is_symlink():
            shutil.rmtree(staging, ignore_errors=True)
        if not staging.exists():
            marker.unlink(missing_ok=True)
    except OSError:
        return
    finally:
        os.close(fd)


def _host() -> str:
    """This host's name, as ``socket.gethostname`` gives it (POSIX, as ``fcntl``), without the socket module."""
    return os.uname().nodename


def _owner_is_gone(text: str) -> bool:
    lines = text.splitlines()
    if not lines or lines[0] != _MARK:
        return False
    fields = dict(line.partition(" ")[::2] for line in lines[1:])
    pid = fields.get("pid", "")
    if fields.get("host") != _host() or not pid.isdigit() or int(pid) == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except OSError:  # running under another user
        return False
    return False


@contextlib.contextmanager
def _locked(targets: Sequence[Path]) -> Iterator[None]:
    """Hold the lock ``.NAME.lock`` beside each of ``targets`` (in name order, so two runs never
    wait for each other's); each is removed when released."""
    with contextlib.ExitStack() as stack:
        for target in sorted(set(targets)):
            stack.enter_context(_lock_one(target))
        yield


@contextlib.contextmanager
def _lock_one(target: Path) -> Iterator[None]:
    path = target.parent / f".{target.name}.lock"
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as err:
            raise OutputError(f"cannot write into {target.parent}: {err.strerror or err}") from err
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:  # a file system without locks: as before locks, the last one wins
            break
        except BaseException:
            os.close(fd)
            raise
        if _same_file(fd, path):
            break
        os.close(fd)  # its holder removed it while we waited: lock the one that is there now
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)


def _same_file(fd: int, path: Path) -> bool:
    try:
        here = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (here.st_dev, here.st_ino) == (mine.st_dev, mine.st_ino)


@contextlib.contextmanager
def _staging(targets: Sequence[Path], cannot: str) -> Iterator[Path]:
    """A new staging folder with its marker beside ``targets`` (which share a parent), once the
    stale ones of each target are gone; removed on the way out, with the parent folders made for
    it unless a target exists then. ``cannot`` begins the OutputError of a failure to make it."""
    parent = targets[0].parent
    missing = [p for p in (parent, *parent.parents) if not p.exists()]
    tmp, marker = None, None
    try:
        with _signals_deferred():  # a folder without its marker would never be removed
            try:
                parent.mkdir(parents=True, exist_ok=True)
                for target in targets:
                    _remove_stale(target)
                tmp = Path(tempfile.mkdtemp(prefix=f".{targets[0].name}.", dir=parent))
                marker = _Marker(tmp)
                os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; outputs are ordinary files
            except OSError as err:
                raise OutputError(f"{cannot}: {err.strerror or err}") from err
        yield tmp
    finally:
        with _signals_deferred():
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
            if marker is not None:
                marker.release()
            if not any(os.path.lexists(t) for t in targets):
                for p in missing:  # deepest first
                    with contextlib.suppress(OSError):
                        p.rmdir()


def check_output_dir(
    outdir: Path,
    *,
    force: bool,
    owned: tuple[str, ...] = (),
    inputs: Sequence[Path] = (),
    ours: tuple[str, ...] = (),
) -> None:
    """Raise OutputError if ``outdir`` is a file, or a non-empty folder and ``force`` is False, or
    if one of the files it would write (``owned``) is one of the ``inputs``: an output never
    replaces an input, even with ``force``. Entries named in ``ours`` (written there by this very
    run, such as compare's results store) do not make the folder non-empty. A folder at a URL is
    checked there."""
    sources = {p.resolve() for p in inputs}
    for name in owned:
        if (outdir / name).resolve() in sources:
            raise OutputError(
                f"{outdir / name} is an input log, and this command writes {name} there; "
                "outputs never replace an input: choose another folder with -o"
            )
    if isinstance(outdir, RemotePath):
        from stiffcli.io.remote import check_remote_output  # the machinery of URLs: loaded for URLs only

        check_remote_output(outdir, force=force, ours=ours)
        return
    if outdir.exists() and not outdir.is_dir():
        raise OutputError(f"output path {outdir} is a file, not a folder; choose another with -o")
    if not force and _holds_more(outdir, ours):
        raise OutputError(f"output folder {outdir} is not empty; pass --force to overwrite or choose another with -o")


def _holds_more(outdir: Path, ours: tuple[str, ...]) -> bool:
    """Whether ``outdir`` is a file, or a folder with an entry not named in ``ours``."""
    return outdir.is_file() or (outdir.is_dir() and any(p.name not in ours for p in outdir.iterdir()))


@contextlib.contextmanager
def staged_dir(
    outdir: Path,
    *,
    force: bool,
    owned: tuple[str, ...] = (),
    ours: tuple[str, ...] = (),
    reading: bool = False,
    ending: bool = False,
) -> Iterator[Path]:
    """Yield a staging folder beside ``outdir``; on success its entries move into ``outdir``.

    Entries may be files or folders; a folder replaces the old entry of its name whole. Entries
    named in ``owned`` that the new run did not write are removed from ``outdir``, so a forced
    rerun never leaves a stale output beside fresh ones. On any exception (and ``Interrupted``) the
    staging folder, and any parent folder made for it, are removed and ``outdir`` is left as it
    was. The final step holds ``outdir``'s lock and checks again, without ``force``, that
    ``outdir`` is still missing or empty: of two runs into one new folder one wins, the other
    raises OutputError; with ``force`` the folder holds the whole output of one of them. Entries
    named in ``ours`` (this run's own, written there meanwhile) count in neither check and stay.

    An OSError of the block becomes the OutputError that names ``outdir``; with ``reading`` (a block
    that also reads a log) the block's errors pass as they are, and it wraps its own writing in
    ``writing_into(outdir)``.

    An ``outdir`` at a URL is staged in the temporary folder and uploaded file by file in the final
    step (``stiffcli.io.remote.put_folder``: summary.json last).

    A stop signal in the final step stops the command once the step is done (``Interrupted``);
    with ``ending`` (the last output of the command: only its lines are left to print) it does
    not, as the new output is in place: the command ends with its status.
    """
    check_output_dir(outdir, force=force, ours=ours)
    if isinstance(outdir, RemotePath):
        with _staged_upload(outdir, force=force, owned=owned, ours=ours, reading=reading, ending=ending) as tmp:
            yield tmp
        return
    with _staging([outdir], f"cannot create output folder {outdir}") as tmp:
        with contextlib.nullcontext() if reading else writing_into(outdir):
            yield tmp
        with _signals_deferred(ending=ending), _locked([outdir]):
            _commit_dir(tmp, outdir, force=force, owned=owned, ours=ours)


@contextlib.contextmanager
def writing_into(outdir: Path) -> Iterator[None]:
    """An OSError of the block (writing the staged outputs) as the OutputError that names ``outdir``."""
    try:
        yield
    except OutputError:
        raise
    except OSError as err:
        raise OutputError(f"cannot write into {outdir}: {err.strerror or err}") from err


@contextlib.contextmanager
def _staged_upload(
    outdir: RemotePath, *, force: bool, owned: tuple[str, ...], ours: tuple[str, ...], reading: bool, ending: bool
) -> Iterator[Path]:
    """``staged_dir`` for a folder at a URL: a local temporary folder, uploaded in the final step
    (a stop signal waits for its end), removed however the block ends."""
    from stiffcli.io.remote import put_folder  # the machinery of URLs: loaded for URLs only

    tmp = None
    try:
        with _signals_deferred():  # a folder made is a folder removed
            tmp = Path(tempfile.mkdtemp(prefix="stiffcli-upload-"))
        with contextlib.nullcontext() if reading else writing_into(outdir):
            yield tmp
        with _signals_deferred(ending=ending):
            put_folder(tmp, outdir, force=force, owned=owned, ours=ours)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _commit_dir(tmp: Path, outdir: Path, *, force: bool, owned: tuple[str, ...], ours: tuple[str, ...]) -> None:
    if not force and _holds_more(outdir, ours):
        raise OutputError(
            f"output folder {outdir} was written by another run meanwhile; its results are kept: "
            "pass --force to replace them or choose another with -o"
        )
    written = {item.name for item in tmp.iterdir()}
    try:
        if not outdir.exists():
            os.rename(tmp, outdir)
        else:
            _move_entries(tmp, outdir, drop=set(owned) - written)
    except OSError as err:
        raise OutputError(f"cannot write into {outdir}: {err.strerror or err}") from err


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


@contextlib.contextmanager
def staged_files(targets: Sequence[Path], *, force: bool, ending: bool = False) -> Iterator[list[Path]]:
    """Yield a staging path for each of ``targets``, not yet made: the caller writes a file or a
    folder there. On success each replaces its target (a folder an old folder whole), all in one
    final step under the targets' locks; on any exception (and ``Interrupted``) nothing changes.

    Raises:
        OutputError: a target exists and ``force`` is False (checked first, and again in the final
            step: another run may have written it meanwhile), or the files cannot be written.
    """
    targets = list(targets)
    if any(isinstance(p, RemotePath) for p in targets):
        with _staged_puts(targets, force=force, ending=ending) as uploads:
            yield uploads
        return
    for path in targets:
        if os.path.lexists(path) and not force:
            raise OutputError(f"{path} exists; pass --force to overwrite it")
    with contextlib.ExitStack() as stack:
        tmps: dict[Path, Path] = {}  # a staging folder in each parent folder
        for path in targets:
            if path.parent not in tmps:
                group = [p for p in targets if p.parent == path.parent]
                tmps[path.parent] = stack.enter_context(_staging(group, f"cannot write {path}"))
        try:
            yield [tmps[p.parent] / p.name for p in targets]
        except OutputError:
            raise
        except OSError as err:
            raise OutputError(f"cannot write {targets[0]}: {err.strerror or err}") from err
        with _signals_deferred(ending=ending), _locked(targets):
            _commit_files([(tmps[p.parent] / p.name, p) for p in targets], force=force)


@contextlib.contextmanager
def _staged_puts(targets: Sequence[Path], *, force: bool, ending: bool) -> Iterator[list[Path]]:
    """``staged_files`` for targets at URLs: staged in a temporary folder, then uploaded one by one
    (object stores have no rename), the first target last, so that the log appears after its
    sidecar."""
    from stiffcli.io.remote import check_remote_file, put_entry  # the machinery of URLs: loaded for URLs only

    remote = [p for p in targets if isinstance(p, RemotePath)]
    if len(remote) != len(targets):
        raise OutputError(f"cannot write {remote[0]} together with local files; write them in separate runs")
    for path in remote:
        check_remote_file(path, force=force, folder=None)
    tmp = None
    try:
        with _signals_deferred():
            tmp = Path(tempfile.mkdtemp(prefix="stiffcli-upload-"))
        tmps = [tmp / str(i) / p.name for i, p in enumerate(remote)]
        for t in tmps:
            t.parent.mkdir()
        try:
            yield tmps
        except OutputError:
            raise
        except OSError as err:
            raise OutputError(f"cannot write {remote[0]}: {err.strerror or err}") from err
        with _signals_deferred(ending=ending):
            for path in remote:
                check_remote_file(path, force=force, folder=None)  # again: another run may have written it
            for local, path in reversed(list(zip(tmps, remote, strict=True))):
                put_entry(local, path)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _commit_files(pairs: Sequence[tuple[Path, Path]], *, force: bool) -> None:
    """Move each staged entry onto its target; if one fails, put back what was replaced."""
    if not force:
        for _, path in pairs:
            if os.path.lexists(path):
                raise OutputError(
                    f"{path} was written by another run meanwhile; it is kept: pass --force to overwrite it"
                )
    done: list[tuple[Path, Path | None]] = []  # (target, where its old entry is kept)
    path = pairs[0][1]
    try:
        for new, path in pairs:
            old = _keep_old(new, path)
            os.replace(new, path)
            done.append((path, old))
    except OSError as err:
        for path_done, old in reversed(done):
            with contextlib.suppress(OSError):
                if old is None:
                    _remove(path_done)
                elif old.is_dir() and not old.is_symlink():
                    _remove(path_done)
                    os.rename(old, path_done)
                else:
                    os.replace(old, path_done)
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from err


def _keep_old(new: Path, path: Path) -> Path | None:
    """Keep the old entry at ``path`` in the staging folder of ``new`` until the final step is
    through: a folder that a folder replaces moves there, a file gets a second link there (where
    the file system allows it). Returns where it is kept, or None."""
    if not os.path.lexists(path):
        return None
    kept = new.parent / ".replaced" / path.name
    kept.parent.mkdir(exist_ok=True)
    if path.is_dir() and not path.is_symlink():
        if not new.is_dir():
            return None  # a file does not replace a folder: os.replace fails and says so
        os.rename(path, kept)
        return kept
    try:
        os.link(path, kept, follow_symlinks=False)
    except OSError:
        return None
    return kept


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def write_files_atomically(files: dict[Path, str], *, force: bool, ending: bool = False) -> None:
    """Write text files so that they appear whole and together; refuse to overwrite without
    ``force`` (see ``staged_files``, and ``staged_dir`` for ``ending``)."""
    paths = list(files)
    with staged_files(paths, force=force, ending=ending) as tmps:
        for tmp, path in zip(tmps, paths, strict=True):
            try:
                tmp.write_text(files[path])
            except OSError as err:
                raise OutputError(f"cannot write {path}: {err.strerror or err}") from err


def check_output_file(path: Path, *, force: bool, folder: bool = False, example: str = "") -> None:
    """Raise OutputError unless ``path`` may be written as a new file (a folder with ``folder``):
    a folder where a file goes (or a file where a folder goes), a device, pipe or socket, or a
    parent that is a file are refused even with ``force``; an existing output without ``force``.
    ``example`` names a file the message suggests inside a folder given by mistake. ``path``
    itself is not touched. A ``path`` at a URL is checked there."""
    if isinstance(path, RemotePath):
        from stiffcli.io.remote import check_remote_file  # the machinery of URLs: loaded for URLs only

        check_remote_file(path, force=force, folder=folder)
        return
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
def reserved_file(path: Path, *, force: bool, example: str = "", ending: bool = False) -> Iterator[Path]:
    """Check that ``path`` can be written and hold an empty staged file for it (mode 0666 & ~umask,
    as every output) while the ``with`` block makes the content: long work (a training) starts only
    once its output is known to be writable. The block writes into the yielded path; when it ends
    without an exception, that file replaces ``path`` in the final step of ``staged_files`` (locked,
    checked again); on any exception, ``Interrupted`` too, ``path`` is left as it was.

    Raises:
        OutputError: see ``check_output_file``; the folder cannot be made or written into (before
            the block runs); the file cannot be moved into place.
    """
    check_output_file(path, force=force, example=example)
    with staged_files([path], force=force, ending=ending) as (tmp,):
        try:
            tmp.touch(mode=0o666)  # the umask applies, as to every output
        except OSError as err:
            raise OutputError(f"cannot write {path}: {err.strerror or err}") from err
        yield tmp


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
