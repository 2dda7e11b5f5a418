"""Path validation and safe writes (stdlib only).

The rules every output of choreocam follows (README, "Outputs"):

* **Checked before any work** (:func:`check_output`, :func:`check_output_folder`): an existing output is
  refused unless ``force``; an output that is one of the inputs is refused (through links too); the folder it goes
  into must exist and be writable (tried with a temporary file); a folder given where a file is expected, or a
  special file other than a character device or a FIFO, is refused.
* **Atomic** (:func:`atomic_write`): the bytes go to a temporary file in the destination's folder, which is renamed
  over the destination at the end, so a reader sees the old file or the complete new one. A symbolic link is
  followed and its target replaced (the link stays a link); a character device (``/dev/null``) or a FIFO is
  written through, never renamed over.
* **Modes as a plain ``open()``**: a new file gets ``0o666 & ~umask``; an overwritten one keeps its mode.
* **One error**: a failure of the system (no space left, file size limit, permission) is a
  :class:`~choreocam.core.errors.WriteError` naming the output; the temporary file is removed.
* **Sets of files** (:class:`StagedFolder`): a command that writes several files (``film``) writes them into a
  hidden folder inside the output folder and moves them into place at the end, with SIGINT/SIGTERM held back
  during the moves; a lock on the output folder keeps two runs from interleaving.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO

from choreocam.core.errors import UsageError, WriteError

__all__ = [
    "PathLike",
    "StagedFolder",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output",
    "check_output_folder",
    "commit_temp",
    "ensure_distinct",
    "new_file_mode",
    "require_file",
    "temp_beside",
]

PathLike = str | os.PathLike[str]

#: Prefix of the hidden staging folders of :class:`StagedFolder` (swept by the next run when left by a kill).
STAGING_PREFIX = ".choreocam-partial-"


def require_file(path: PathLike, *, what: str = "input file") -> Path:
    """Return ``path`` as a :class:`Path` after checking that it names an existing regular file.

    Raises:
        UsageError: the path does not exist or is not a regular file.
    """
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{p}: {what} does not exist")
    if not p.is_file():
        raise UsageError(f"{p}: {what} is not a regular file")
    return p


def ensure_distinct(output: PathLike, *inputs: PathLike) -> None:
    """Refuse to write ``output`` when it is one of ``inputs`` (inputs are never overwritten).

    Raises:
        UsageError: ``output`` resolves to the same file as one of the inputs.
    """
    out = Path(output)
    for inp in inputs:
        src = Path(inp)
        same = out.resolve() == src.resolve()
        if not same and out.exists() and src.exists():
            same = os.path.samefile(out, src)
        if same:
            raise UsageError(f"{out}: output would overwrite the input file {src}; choose another output path")


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask would race with other threads)
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def new_file_mode() -> int:
    """The mode a plain ``open(path, "w")`` gives a new file under the current umask (0o644 under 022)."""
    return 0o666 & ~_umask()


def _real(path: Path) -> Path:
    """The file a write to ``path`` lands in: a symbolic link's target (followed to its end), else ``path``.

    A link to a device or pipe (``/dev/stdout`` when the output is piped) stays the link: it is written through.
    """
    if not path.is_symlink():
        return path
    try:
        if not stat.S_ISREG(os.stat(path).st_mode) and not stat.S_ISDIR(os.stat(path).st_mode):
            return path
    except OSError:
        pass
    return Path(os.path.realpath(path))


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "folder"), (stat.S_ISBLK, "block device"), (stat.S_ISSOCK, "socket"),
                       (stat.S_ISCHR, "character device"), (stat.S_ISFIFO, "FIFO")):
        if test(mode):
            return name
    return "special file"


def _write_through(mode: int) -> bool:
    return stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)


def _stream_name(path: Path) -> bool:
    """``/dev/stdout``, ``/dev/fd/3``, ``/proc/self/fd/1``...: a stream the shell opened, written through as it is
    (even when the shell redirected it to a regular file, which it created before choreocam started)."""
    text = os.path.abspath(path)
    return text in ("/dev/stdout", "/dev/stderr") or text.startswith(("/dev/fd/", "/proc/self/fd/"))


def _describe(err: OSError) -> str:
    if err.errno == errno.ENOSPC:
        return "no space left on the device"
    if err.errno == errno.EFBIG:
        return "file too large (file size limit reached)"
    return err.strerror or str(err)


def _stat(real: Path, shown: Path) -> os.stat_result | None:
    """``os.stat(real)``, ``None`` when nothing is there; any other failure is a WriteError naming ``shown``."""
    try:
        return os.stat(real)
    except FileNotFoundError:
        return None
    except OSError as err:
        raise WriteError(f"{shown}: cannot write: {_describe(err)}") from None


def _probe_folder(dest: Path, folder: Path) -> None:
    try:
        fd, name = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".probe", dir=folder)
    except OSError as err:
        raise WriteError(f"{dest}: cannot write into the folder {folder}: {_describe(err)}") from None
    os.close(fd)
    os.unlink(name)


def check_output(path: PathLike, *, force: bool = False, inputs: Iterable[PathLike | None] = (),
                 what: str = "output") -> Path:
    """Check, before any work, that ``path`` may be written; returns it as a :class:`Path`.

    Args:
        path: the output file.
        force: allow replacing an existing regular file.
        inputs: files the command reads (``None`` entries are skipped): the output must be none of them.
        what: how to name the output in messages.

    Raises:
        UsageError: the output exists (without ``force``), is a folder or a special file that cannot be written
            through, is an input, or its folder does not exist.
        WriteError: its folder cannot be written into.
    """
    p = Path(path)
    if _stream_name(p):
        return p
    ensure_distinct(p, *[i for i in inputs if i is not None])
    real = _real(p)
    st = _stat(real, p)
    if st is not None:
        if _write_through(st.st_mode):
            return p  # /dev/null, a FIFO: written through, nothing is replaced
        if stat.S_ISDIR(st.st_mode):
            raise UsageError(f"{p}: is a folder; the {what} must be a file path")
        if not stat.S_ISREG(st.st_mode):
            raise UsageError(f"{p}: is a {_kind(st.st_mode)}; the {what} must be a regular file")
        if not force:
            raise UsageError(f"{p}: already exists; use --force to overwrite it")
    folder = real.parent
    if not folder.is_dir():
        raise UsageError(f"{p}: the {what}'s folder {folder} does not exist")
    _probe_folder(p, folder)
    return p


def check_output_folder(folder: PathLike, *, names: Iterable[str], force: bool = False,
                        inputs: Iterable[PathLike | None] = (), create: bool = True) -> Path:
    """Check, before any work, an output folder and the files ``names`` a command will write into it.

    The folder itself may be missing (it is created by the command when ``create``), its parent must exist.

    Raises:
        UsageError: the path is a file, its parent is missing, one of ``names`` exists (without ``force``) or
            is an input.
        WriteError: the folder (or its parent) cannot be written into.
    """
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: is not a folder; the output must be a folder")
    if not out.exists():
        parent = out.parent
        if not create or not parent.is_dir():
            raise UsageError(f"{out}: the output folder's parent {parent} does not exist")
        _probe_folder(out, parent)
        return out
    names = list(names)
    existing = [n for n in names if (out / n).exists() or (out / n).is_symlink()]
    if existing and not force:
        verb = "exists" if len(existing) == 1 else "exist"
        raise UsageError(f"{out}: {', '.join(existing)} already {verb}; use --force to overwrite")
    resolved = [Path(i) for i in inputs if i is not None]
    for n in names:
        ensure_distinct(out / n, *resolved)
    _probe_folder(out, out)
    return out


def temp_beside(dest: PathLike, *, suffix: str = ".tmp") -> Path:
    """A new empty temporary file for ``dest``: in its folder (so that :func:`commit_temp` can rename), or in the
    system's temporary folder when ``dest`` is written through (a device or FIFO)."""
    d = Path(dest)
    real = _real(d)
    folder = real.parent if str(real.parent) else Path(".")
    through = real.exists() and (_write_through(os.stat(real).st_mode) or _stream_name(d))
    if not through and not folder.is_dir():
        raise UsageError(f"{d}: output folder {folder} does not exist")
    try:
        fd, name = tempfile.mkstemp(prefix=f".{real.name}.", suffix=suffix, dir=None if through else folder)
    except OSError as err:
        raise WriteError(f"{d}: cannot write into {folder}: {_describe(err)}") from None
    os.close(fd)
    return Path(name)


def commit_temp(tmp: PathLike, dest: PathLike) -> Path:
    """Move the finished temporary file ``tmp`` to ``dest``: renamed over a regular file (keeping its mode) or a new
    one (the umask's mode); copied into a character device or FIFO. ``tmp`` is gone afterwards.

    Raises:
        UsageError: ``dest`` is a folder or another special file.
        WriteError: the system refused.
    """
    t, d = Path(tmp), Path(dest)
    real = _real(d)
    try:
        try:
            st = os.stat(real)
        except FileNotFoundError:
            st = None
        if st is not None and (_write_through(st.st_mode) or _stream_name(d)):
            with open(t, "rb") as src, open(real, "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
            t.unlink()
            return d
        if st is not None and not stat.S_ISREG(st.st_mode):
            raise UsageError(f"{d}: is a {_kind(st.st_mode)}; refusing to replace it with a file")
        os.chmod(t, stat.S_IMODE(st.st_mode) if st is not None else new_file_mode())
        os.replace(t, real)
    except OSError as err:
        t.unlink(missing_ok=True)
        raise WriteError(f"{d}: cannot write: {_describe(err)}") from None
    except BaseException:
        t.unlink(missing_ok=True)
        raise
    return d


def atomic_write(path: PathLike, write: Callable[[IO[bytes]], None]) -> Path:
    """Write a file atomically: ``write`` fills a temporary file in the same folder, which is then renamed.

    If ``write`` raises, the temporary file is removed and an existing file at ``path`` is left untouched. A
    character device or FIFO is written through; a symbolic link's target is replaced.

    Returns:
        The destination path.

    Raises:
        UsageError: the folder does not exist, or ``path`` is a folder or another special file.
        WriteError: the system refused the write (no space, file size limit, permission, ...).
    """
    dest = Path(path)
    real = _real(dest)
    st = _stat(real, dest)
    if st is not None and (_write_through(st.st_mode) or _stream_name(dest)):
        try:
            with open(real, "wb") as fh:
                write(fh)
        except OSError as err:
            raise WriteError(f"{dest}: cannot write: {_describe(err)}") from None
        return dest
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise UsageError(f"{dest}: is a {_kind(st.st_mode)}; the output must be a regular file")
    folder = real.parent if str(real.parent) else Path(".")
    if not folder.is_dir():
        raise UsageError(f"{dest}: output folder {folder} does not exist")
    tmp = temp_beside(dest)
    try:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise WriteError(f"{dest}: cannot write: {_describe(err)}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    commit_temp(tmp, dest)
    return dest


def atomic_write_bytes(path: PathLike, data: bytes | bytearray | memoryview) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, then rename)."""
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (temporary file, then rename)."""
    return atomic_write_bytes(path, text.encode(encoding))


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back (delivered at the end) while a few renames run; a no-op off the main thread."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class StagedFolder:
    """Write a set of files into ``out`` so that it holds either its old files or the whole new set.

    Use as a context manager: :attr:`dir` is a hidden folder inside ``out`` to write the files into; on a normal
    exit :meth:`commit` moves them into place (SIGINT/SIGTERM held back during the moves) and removes the files
    of ``replaces`` that the new set lacks; on an exception (or Ctrl-C, SIGTERM) the hidden folder is removed, and
    ``out`` too when this run created it and it is empty. A SIGKILL leaves the hidden folder, which the next run
    into ``out`` removes. An exclusive lock on ``out`` (``flock``, released by the kernel when the process dies)
    makes a second run into the same folder refuse at once.

    Raises (on entry):
        UsageError: another run is writing into ``out``, or ``out`` is not a folder.
    """

    def __init__(self, out: PathLike, *, replaces: Iterable[str] = ()) -> None:
        self.out = Path(out)
        self.replaces = tuple(replaces)
        self.dir = self.out
        self._created = False
        self._lock_fd: int | None = None

    def __enter__(self) -> StagedFolder:
        try:  # a signal at any point in here (even right after the staging folder exists) cleans up
            self._enter()
            return self
        except BaseException:
            self._release(failed=True)
            raise

    def _enter(self) -> None:
        if not self.out.exists():
            try:
                self.out.mkdir()
            except FileExistsError:
                pass
            except OSError as err:
                raise WriteError(f"{self.out}: cannot create the output folder: {_describe(err)}") from None
            else:
                self._created = True
        if not self.out.is_dir():
            raise UsageError(f"{self.out}: is not a folder; the output must be a folder")
        fd = os.open(self.out, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            self._created = False  # the other run's folder
            raise UsageError(f"{self.out}: another choreocam run is writing into this folder; wait for it to "
                             "finish or choose another folder") from None
        self._lock_fd = fd
        try:
            for stale in self.out.glob(f"{STAGING_PREFIX}*"):  # left by a killed run (we hold the lock)
                shutil.rmtree(stale, ignore_errors=True)
            self.dir = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.out))
        except OSError as err:
            raise WriteError(f"{self.out}: cannot write into the output folder: {_describe(err)}") from None

    def commit(self) -> dict[str, Path]:
        """Move every file of the staging folder into ``out``; returns name → final path."""
        moved: dict[str, Path] = {}
        names = sorted(p.name for p in self.dir.iterdir())
        with _signals_held():
            try:
                for name in names:
                    moved[name] = commit_temp(self.dir / name, self.out / name)
                for name in self.replaces:
                    if name not in moved and (self.out / name).is_file():
                        (self.out / name).unlink()
            finally:
                shutil.rmtree(self.dir, ignore_errors=True)
        return moved

    def _release(self, *, failed: bool) -> None:
        with _signals_held():  # a second Ctrl-C does not cut the clean-up short
            if failed:
                if self.dir != self.out:
                    shutil.rmtree(self.dir, ignore_errors=True)
                if self._created:
                    with contextlib.suppress(OSError):
                        self.out.rmdir()  # only when empty
            if self._lock_fd is not None:
                os.close(self._lock_fd)
                self._lock_fd = None

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is not None:
            self._release(failed=True)
            return
        try:
            self.commit()
        except BaseException:
            self._release(failed=True)
            raise
        self._release(failed=False)
