"""Output files: checked before a run starts, written beside their place, renamed in when done.

A result file `out.csv` is written as `out.csv.partial`, locked (flock) for as long as the run
writes it, and renamed to `out.csv` when the run ends, whether it succeeded, failed or was
interrupted (the rows recorded so far are complete lines).  A second run that targets the same
file while the first is writing it is refused before it starts (OutputError), so two runs never
splice one file.  A process killed with `kill -9` leaves `out.csv.partial`, every row it wrote
readable; the next run to the same file removes it and starts a new one.

Outputs cannot be redirected: a FILE that exists and is not a regular file (a device such as
/dev/null, a symbolic link, a FIFO, a folder) is refused, and so is a `FILE.partial` that is not
a regular file; the partial file is always created anew (O_CREAT|O_EXCL|O_NOFOLLOW), never
opened through a link or reused, and binary outputs go through a temporary file of a random name
in the same folder.  A write that fails (a full disk) is an OutputError: the previous FILE is
left as it was, and the CSV rows written so far stay in `FILE.partial`.
"""
import fcntl
import os
import stat
import tempfile
from pathlib import Path

from .errors import OutputError

PARTIAL_SUFFIX = ".partial"
#: a folder with less free space than this is refused before the run (it could not hold a header)
MIN_FREE_BYTES = 4096
_CREATE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


def _reason(exc):
    return exc.strerror or str(exc)


def refuse_unless_regular(path, what):
    """OutputError if `path` exists and is not a regular file (not following a link)."""
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):     # nothing there (its folder is checked apart)
        return
    except OSError as exc:
        raise OutputError(f"{what} {path}: cannot be examined ({_reason(exc)})") from None
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{what} {path}: is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        kind = "a symbolic link" if stat.S_ISLNK(st.st_mode) else "a device, FIFO or socket"
        raise OutputError(f"{what} {path}: not a regular file ({kind}); refused, it would be "
                          "replaced")


def check_path(path, what, suffixes=None):
    """Raise OutputError unless `path` can be created or replaced; create its folder.

    what: the option that named it ('--csv'); suffixes: allowed suffixes ('.png',) or None.
    """
    if path is None:
        return None
    text = os.fspath(path)
    if not text or "\x00" in text:
        raise OutputError(f"{what} {text!r}: not a usable file name")
    p = Path(text)
    refuse_unless_regular(p, what)
    if suffixes and p.suffix.lower() not in suffixes:
        raise OutputError(f"{what} {p}: expected a file name ending in {' or '.join(suffixes)}")
    parent = p.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot create its folder {parent} "
                          f"({_reason(exc)})") from None
    if not parent.is_dir():
        raise OutputError(f"{what} {p}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {p}: the folder {parent} is not writable")
    try:
        vfs = os.statvfs(parent)
        free = vfs.f_bavail * vfs.f_frsize
    except OSError:
        free = None
    if free is not None and free < MIN_FREE_BYTES:
        raise OutputError(f"{what} {p}: no space left in {parent} ({free} bytes free)")
    return p


def _create_exclusive(partial, what, path):
    """A new regular file at `partial`, locked; a stale one (a killed run's) is removed first."""
    for _ in range(8):
        try:
            fd = os.open(partial, _CREATE, 0o644)
        except FileExistsError:
            pass
        except OSError as exc:
            raise OutputError(f"{what} {path}: cannot be written ({_reason(exc)})") from None
        else:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:       # another run opened our new file already: it is writing
                os.close(fd)
                raise OutputError(f"{what} {path}: another run is writing it "
                                  f"({partial.name} is locked)") from None
            return fd
        refuse_unless_regular(partial, what)
        try:        # a regular file left by a killed run, or one another run is writing
            old = os.open(partial, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise OutputError(f"{what} {path}: {partial.name} cannot be opened "
                              f"({_reason(exc)})") from None
        try:
            fcntl.flock(old, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(old)
            raise OutputError(f"{what} {path}: another run is writing it "
                              f"({partial.name} is locked)") from None
        try:        # ours to remove while we hold its lock; never written to
            os.unlink(partial)
        except FileNotFoundError:
            pass
        finally:
            os.close(old)
    raise OutputError(f"{what} {path}: {partial.name} keeps being recreated by another process")


class PartialFile:
    """A text file written as `<path>.partial` under an exclusive lock, renamed to `<path>`
    by close().  OutputError if another process holds the lock, if either name is not a
    regular file, or when a write fails (then `<path>` is left as it was)."""

    def __init__(self, path, what="output"):
        self.path = Path(path)
        self.what = what
        self.partial = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        refuse_unless_regular(self.path, what)
        fd = _create_exclusive(self.partial, what, self.path)
        self.file = os.fdopen(fd, "w", newline="", encoding="utf-8")
        self.failed = False

    def write(self, text):
        """Write and flush `text`; OutputError (the partial file kept) if the disk refuses."""
        try:
            self.file.write(text)
            self.file.flush()
        except OSError as exc:
            self.failed = True
            raise OutputError(f"{self.what} {self.path}: cannot be written ({_reason(exc)}); the "
                              f"rows written so far are in {self.partial.name}, "
                              f"{self.path.name} was left as it was") from None

    def close(self):
        """Flush, sync and rename into place (the lock goes with the descriptor).  After a
        failed write the partial file stays and `<path>` is not touched."""
        if self.file.closed:
            return
        try:
            if self.failed:
                return
            try:
                self.file.flush()
                os.fsync(self.file.fileno())
            except OSError as exc:
                self.failed = True
                raise OutputError(f"{self.what} {self.path}: cannot be written "
                                  f"({_reason(exc)}); the rows written so far are in "
                                  f"{self.partial.name}, {self.path.name} was left as it was"
                                  ) from None
            refuse_unless_regular(self.path, self.what)     # not replaced by a link meanwhile
            os.replace(self.partial, self.path)
        finally:
            try:
                self.file.close()
            except OSError:
                pass


def replace_with(path, write, what="output"):
    """Write a binary output by `write(binary file object)` into a new temporary file of a
    random name beside `path`, and rename it onto `path`.  OutputError if `path` is not a
    regular file or the write fails (then `path` is left as it was)."""
    path = Path(path)
    refuse_unless_regular(path, what)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=PARTIAL_SUFFIX,
                                   dir=path.parent or ".")
    except OSError as exc:
        raise OutputError(f"{what} {path}: cannot be written ({_reason(exc)})") from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)     # as an ordinary open would make it, not mkstemp's 0600
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        refuse_unless_regular(path, what)
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"{what} {path}: cannot be written ({_reason(exc)}); "
                          f"{path.name} was left as it was") from None
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)
