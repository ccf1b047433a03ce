"""Output files: checked before a run starts, written beside their place, renamed in when done.

A result file `out.csv` is written as `out.csv.partial`, locked (flock) for as long as the run
writes it, and renamed to `out.csv` when the run ends, whether it succeeded, failed or was
interrupted (the rows recorded so far are complete lines).  A second run that targets the same
file while the first is writing it is refused before it starts (OutputError), so two runs never
splice one file.  A process killed with `kill -9` leaves `out.csv.partial`, every row it wrote
readable; the next run to the same file replaces it.
"""
import fcntl
import os
from pathlib import Path

from .errors import OutputError

PARTIAL_SUFFIX = ".partial"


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
    if p.is_dir():
        raise OutputError(f"{what} {p}: is a folder, not a file")
    if suffixes and p.suffix.lower() not in suffixes:
        raise OutputError(f"{what} {p}: expected a file name ending in {' or '.join(suffixes)}")
    parent = p.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot create its folder {parent} "
                          f"({exc.strerror or exc})") from None
    if not parent.is_dir():
        raise OutputError(f"{what} {p}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {p}: the folder {parent} is not writable")
    if p.exists() and not os.access(p, os.W_OK) and not os.access(parent, os.W_OK):
        raise OutputError(f"{what} {p}: exists and cannot be replaced")
    return p


class PartialFile:
    """A text file written as `<path>.partial` under an exclusive lock, renamed to `<path>`
    by close().  OutputError if another process holds the lock."""

    def __init__(self, path, what="output"):
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        try:
            fd = os.open(self.partial, os.O_WRONLY | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"{what} {self.path}: cannot be written "
                              f"({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise OutputError(f"{what} {self.path}: another run is writing it "
                              f"({self.partial.name} is locked)") from None
        os.ftruncate(fd, 0)
        self.file = os.fdopen(fd, "w", newline="")

    def close(self):
        """Flush, sync and rename into place (the lock goes with the descriptor)."""
        if self.file.closed:
            return
        try:
            self.file.flush()
            os.fsync(self.file.fileno())
            os.replace(self.partial, self.path)
        finally:
            self.file.close()


def replace_with(path, write):
    """Write a binary output by `write(temporary path)` and rename it onto `path`."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}{PARTIAL_SUFFIX}{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
