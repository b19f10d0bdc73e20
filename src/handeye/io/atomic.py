"""The one atomic writer: every output of a command is written to a temporary file beside its
destination, and the temporary files are renamed over the destinations only when all of them
were written.  An error leaves no output behind (neither a new file nor a half-written one),
names the user's path (never the hidden temporary file), and a replaced file keeps its mode
(a ``600`` result stays ``600``).

:class:`Outputs` collects the files of one command (text or bytes) and commits them together;
:func:`atomic_write` is the one-file form.  Nothing is ever written over a path in ``protect``
(the command's input files).

Text is written as UTF-8, a non-UTF-8 file name in it with its undecodable bytes as ``\\xNN``
(:func:`file_text`).

The commit of a set of files is all-or-nothing:

* every destination is checked before the first rename (its directory is not append-only or
  immutable, an existing file is not immutable or append-only, nor another user's file in a
  sticky directory such as ``/tmp``), and the previous file of every destination is kept (a
  hard link, else a copy) until the last rename succeeded; a rename that still fails puts every
  previous file back (and removes the new ones).  Ctrl-C is held during the renames (so that
  none is half recorded) and then puts the previous files back too;
* the renames hold an advisory lock (``flock``) on each destination directory, so two commands
  writing the same outputs at once leave the whole set of one of them, never a mix.

Destinations that are not plain files:

* a symbolic link is written through: its target is replaced atomically, the link is kept;
* a FIFO or a character device (``/dev/null``, a terminal, ``/dev/stdout``, ``>(cmd)``) is written
  through without being replaced; ``/dev/stdout``, ``/dev/fd/N`` and ``/proc/self/fd/N`` write to
  the command's own descriptor N.  Such a stream cannot be taken back: it is written after the
  renames, and a failure to write it puts the previous files back;
* a block device, a socket or a directory is refused with an error naming it.
"""

from __future__ import annotations

import os
import secrets
import shutil
import stat
import sys
import tempfile
from pathlib import Path

from ..errors import InputFileError, interrupts_held

try:                                    # advisory locks and file attributes: POSIX (Linux) only
    import fcntl
except ImportError:                     # pragma: no cover - Windows
    fcntl = None

#: ``FS_IOC_GETFLAGS`` and the attribute bits that forbid replacing a file (``chattr +i``/``+a``).
_FS_IOC_GETFLAGS, _FS_IMMUTABLE_FL, _FS_APPEND_FL = 0x80086601, 0x10, 0x20


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _same_file(a, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def file_text(text: str) -> str:
    """``text`` as a UTF-8 file can hold it: a file name that is not valid UTF-8 (which Python holds
    with its undecodable bytes as surrogate escapes, ``img_005\\udcff.png``) is written with those
    bytes as ``\\xNN`` (``img_005\\xff.png``, as ``ls -b`` shows it); any other text is unchanged.
    Read back, it is that text: every command reads the file, and the escape names the file."""
    try:
        text.encode("utf-8")
        return text
    except UnicodeEncodeError:
        try:
            return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
        except UnicodeEncodeError:      # a surrogate that is no escaped byte (from a JSON \\ud800)
            return text.encode("utf-8", "backslashreplace").decode("utf-8")


def _reason(e: OSError) -> str:
    return f"cannot write: {e.strerror or e}"


def _own_descriptor(path: Path) -> int | None:
    """The descriptor N that ``path`` names when it is ``/dev/stdout``, ``/dev/fd/N`` or
    ``/proc/self/fd/N`` (or a link to one), else None."""
    fds = {os.path.realpath("/proc/self/fd"), f"/proc/{os.getpid()}/fd"}
    p = os.path.abspath(path)
    for _ in range(40):
        head, name = os.path.split(p)
        head = os.path.realpath(head)
        if head in fds:
            return int(name) if name.isdigit() else None
        p = os.path.join(head, name)
        if not os.path.islink(p):
            return None
        p = os.path.join(head, os.readlink(p))
    return None


def _attributes(path) -> int:
    """The inode flags of ``path`` (``lsattr``), 0 where they cannot be read."""
    if fcntl is None or not sys.platform.startswith("linux"):
        return 0
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    except OSError:
        return 0
    try:
        buf = bytearray(8)
        fcntl.ioctl(fd, _FS_IOC_GETFLAGS, buf)
        return int.from_bytes(buf[:4], sys.byteorder)
    except OSError:
        return 0
    finally:
        os.close(fd)


class _Target:
    """Where one output goes: ``dest`` (the file to rename over, links followed) or ``fd`` (a
    stream written through: FIFO, character device, own descriptor)."""

    def __init__(self, path: Path, content, executable: bool):
        self.path, self.content, self.executable = path, content, executable
        self.dest: Path | None = None
        self.stream = False
        self.fd: int | None = None
        self.tmp: str | None = None
        self.backup: str | None = None
        self.existed = False
        self.renamed = False

    def data(self) -> bytes:
        c = self.content
        if not isinstance(c, str):
            return bytes(c)
        try:
            return c.encode("utf-8")
        except UnicodeEncodeError:      # a non-UTF-8 file name in the text
            return file_text(c).encode("utf-8")

    def resolve(self) -> None:
        """Decide between rename (a regular file, or a new one) and write-through (a stream)."""
        path = self.path
        if _own_descriptor(path) is not None:
            self.stream = True
            return
        try:
            st = os.stat(path)
        except FileNotFoundError:
            st = None
        except OSError as e:            # ELOOP, EACCES on a directory of the link's target
            raise InputFileError(path, f"cannot write: {e.strerror or e}") from None
        if st is None or stat.S_ISREG(st.st_mode):
            dest = Path(os.path.realpath(path)) if os.path.islink(path) else path
            parent = dest.parent if str(dest.parent) else Path(".")
            if not parent.is_dir():
                raise InputFileError(path, f"is a symbolic link to {dest}, whose directory does not exist")
            self.dest, self.existed = dest, st is not None
        elif stat.S_ISFIFO(st.st_mode) or stat.S_ISCHR(st.st_mode):
            self.stream = True
        elif stat.S_ISDIR(st.st_mode):
            raise InputFileError(path, "is a directory; give a file name for the output")
        else:
            kind = "a block device" if stat.S_ISBLK(st.st_mode) else (
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise InputFileError(path, f"is {kind}; an output is a regular file, a FIFO or a character device "
                                       "(such as /dev/null)")

    def check_replaceable(self) -> None:
        """Raise (naming the user's path) where the rename would fail: checked before the first rename."""
        dest, parent = self.dest, self.dest.parent if str(self.dest.parent) else Path(".")
        flags = _attributes(parent)
        if flags & (_FS_IMMUTABLE_FL | _FS_APPEND_FL):
            what = "immutable" if flags & _FS_IMMUTABLE_FL else "append-only"
            raise InputFileError(self.path, f"cannot write: its directory {parent} is {what} (lsattr)")
        if not self.existed:
            return
        flags = _attributes(dest)
        if flags & (_FS_IMMUTABLE_FL | _FS_APPEND_FL):
            what = "immutable" if flags & _FS_IMMUTABLE_FL else "append-only"
            raise InputFileError(self.path, f"cannot replace it: the existing file is {what} (lsattr)")
        try:
            pst, fst = os.stat(parent), os.stat(dest)
        except OSError:
            return
        euid = os.geteuid() if hasattr(os, "geteuid") else 0
        if pst.st_mode & stat.S_ISVTX and euid != 0 and euid not in (pst.st_uid, fst.st_uid):
            raise InputFileError(self.path, f"cannot replace it: it belongs to another user in the sticky "
                                            f"directory {parent}")

    def stage(self, umask: int) -> None:
        """Write the content to a temporary file beside the destination, with the final mode."""
        parent = self.dest.parent if str(self.dest.parent) else Path(".")
        try:
            fd, self.tmp = tempfile.mkstemp(prefix=f".{self.dest.name}.", suffix=".tmp", dir=parent)
        except OSError as e:
            raise InputFileError(self.path, _reason(e)) from None
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(self.data())
            try:
                mode = stat.S_IMODE(os.stat(self.dest).st_mode)
                if self.executable:
                    mode |= (mode & 0o444) >> 2
            except FileNotFoundError:
                mode = (0o777 if self.executable else 0o666) & ~umask
            os.chmod(self.tmp, mode)
        except OSError as e:
            raise InputFileError(self.path, _reason(e)) from None

    def keep_previous(self) -> None:
        """Keep the existing file under a hidden name (a hard link, else a copy) to restore it."""
        if not os.path.exists(self.dest):
            self.existed = False
            return
        parent = self.dest.parent if str(self.dest.parent) else Path(".")
        name = str(parent / f".{self.dest.name}.{secrets.token_hex(4)}.old")
        try:
            os.link(self.dest, name)
        except OSError:
            try:
                shutil.copy2(self.dest, name)
            except OSError as e:
                if os.path.lexists(name):
                    os.unlink(name)
                raise InputFileError(self.path, f"cannot keep a copy of the existing file to restore it if the "
                                                f"commit fails: {e.strerror or e}") from None
        self.backup = name

    def open_stream(self) -> None:
        n = _own_descriptor(self.path)
        try:
            if n is not None:
                if n in (1, 2):
                    (sys.stdout if n == 1 else sys.stderr).flush()
                self.fd = os.dup(n)
            else:
                self.fd = os.open(self.path, os.O_WRONLY | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0))
        except OSError as e:
            raise InputFileError(self.path, _reason(e)) from None

    def write_stream(self) -> None:
        view = memoryview(self.data())
        try:
            while view:
                view = view[os.write(self.fd, view):]
        except OSError as e:
            raise InputFileError(self.path, _reason(e)) from None


class _Locks:
    """Exclusive advisory locks (``flock``) on directories, taken in one order (no deadlock)."""

    def __init__(self, dirs):
        self.dirs = sorted({os.path.realpath(d) for d in dirs})
        self.fds: list[int] = []

    def __enter__(self):
        if fcntl is None:               # pragma: no cover
            return self
        for d in self.dirs:
            try:
                fd = os.open(d, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
            except OSError:             # a directory one may write but not read: no lock to take
                continue
            self.fds.append(fd)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError:             # a file system without flock on directories (some NFS)
                self.fds.pop()
                os.close(fd)
            except BaseException:       # Ctrl-C while waiting for another command's commit
                self.__exit__()
                raise
        return self

    def __exit__(self, *exc):
        for fd in reversed(self.fds):
            os.close(fd)                # closing the descriptor releases its lock
        self.fds = []
        return False


class Outputs:
    """The output files of one command, written together or not at all.

    ``add`` checks a destination at once (its directory exists, it is not a directory, not an
    input, not named twice) and stores its content; ``commit`` writes every content to a
    temporary file in the destination's directory, then renames them all (see the module's
    notes: previous files restored on failure, a lock on the directories, links and streams
    written through).  Use as a context manager to commit on success (and write nothing when
    the block raises)::

        with Outputs(protect=[robot_file]) as out:
            out.add("result.yaml", text)
            out.add("plot.png", png_bytes)
    """

    def __init__(self, protect=()):
        self.protect = [p for p in protect if p is not None]
        self._items: list[tuple[Path, object, bool]] = []

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        return False

    @property
    def paths(self) -> list[str]:
        return [str(p) for p, _, _ in self._items]

    def check(self, path) -> Path:
        """Raise :class:`InputFileError` (naming ``path``) if ``path`` cannot be an output."""
        path = Path(path)
        for p in self.protect:
            if Path(p).exists() and path.exists() and _same_file(p, path):
                raise InputFileError(path, "refusing to overwrite an input file; choose another output path")
        if path.is_dir():
            raise InputFileError(path, "is a directory; give a file name for the output")
        parent = path.parent if str(path.parent) else Path(".")
        if not parent.is_dir():
            what = "is not a directory" if parent.exists() else "does not exist"
            raise InputFileError(path, f"output directory {parent} {what}")
        for q, _, _ in self._items:
            if os.path.abspath(q) == os.path.abspath(path) or (path.exists() and _same_file(q, path)):
                raise InputFileError(path, "two outputs name the same file")
        return path

    def add(self, path, content, *, executable: bool = False) -> Path:
        """Queue ``content`` (str: UTF-8 text, or bytes) for ``path``.

        A new file gets ``0o666`` less the umask (``0o777`` for an ``executable`` script: 755
        with the usual umask 022); a replaced file keeps its mode (a script also gets the
        execute bits wherever it has read bits).
        """
        if not isinstance(content, (str, bytes, bytearray)):
            from ..errors import ArgumentTypeError

            raise ArgumentTypeError(f"{path}: content must be str or bytes, not {type(content).__name__}")
        path = self.check(path)
        self._items.append((path, content, executable))
        return path

    def commit(self) -> list[str]:
        """Write every queued file, all or nothing (see the module's notes).  Returns the paths."""
        targets = [_Target(path, content, executable) for path, content, executable in self._items]
        umask = _umask()
        try:
            for t in targets:
                self.check_again(t.path)
                t.resolve()
            files = [t for t in targets if not t.stream]
            seen: dict = {}
            for t in files:
                key = os.path.abspath(t.dest)
                if key in seen:
                    raise InputFileError(t.path, f"two outputs name the same file ({seen[key]} links to it)")
                seen[key] = t.path
            for t in files:
                t.check_replaceable()
            for t in files:
                t.stage(umask)
            for t in targets:
                if t.stream:
                    t.open_stream()
            with _Locks(t.dest.parent if str(t.dest.parent) else Path(".") for t in files), \
                    interrupts_held() as held:
                try:
                    for t in files:
                        t.keep_previous()
                    for t in files:
                        try:
                            os.replace(t.tmp, t.dest)
                        except OSError as e:
                            raise InputFileError(t.path, _reason(e)) from None
                        t.renamed = True
                    for t in targets:
                        if t.stream:
                            t.write_stream()
                    if held:                # Ctrl-C during the renames: the previous files stay
                        held.clear()
                        raise KeyboardInterrupt
                except BaseException:
                    self._roll_back(files)
                    raise
        finally:
            for t in targets:
                for name in (t.tmp, t.backup):
                    if name is not None and os.path.lexists(name):
                        try:
                            os.unlink(name)
                        except OSError:
                            pass
                if t.fd is not None:
                    os.close(t.fd)
        written = self.paths
        self._items = []
        return written

    @staticmethod
    def _roll_back(files) -> None:
        """Put back the previous file of every destination already renamed over (newest first)."""
        failed = []
        for t in reversed(files):
            if not t.renamed:
                continue
            try:
                if t.backup is not None:
                    os.replace(t.backup, t.dest)
                    t.backup = None
                else:
                    os.unlink(t.dest)
                t.renamed = False
            except OSError as e:
                failed.append(f"{t.path} ({e.strerror or e})")
        if failed:
            kept = [t.backup for t in files if t.renamed and t.backup is not None]
            for t in files:             # keep the copies that could not be put back
                if t.renamed:
                    t.backup = None
            raise InputFileError(failed[0], "the commit failed and the previous file could not be restored"
                                 + (f"; it is kept as {kept[0]}" if kept else ""))

    def check_again(self, path: Path) -> None:
        """Re-check the inputs at commit time (an input may have appeared since ``add``)."""
        for p in self.protect:
            if Path(p).exists() and path.exists() and _same_file(p, path):
                raise InputFileError(path, "refusing to overwrite an input file; choose another output path")


def atomic_write(path, content, *, protect=(), executable: bool = False) -> None:
    """Write ``content`` (str or bytes) to ``path`` via a temporary file and a rename.

    No partial file on failure; a replaced file keeps its mode; never over a path in ``protect``.
    """
    out = Outputs(protect=protect)
    out.add(path, content, executable=executable)
    out.commit()
