"""Input files named by the user: a missing file and one that is not a regular file are told
apart, so `/dev/zero` or a folder given as a file is not reported as "file not found"."""
import os
import stat

from .errors import FileMissingError


def not_regular(path):
    """None if `path` is a regular file (following links), else why not ('file not found',
    'is a folder, not a file', 'not a regular file (a device, FIFO or socket)')."""
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return "file not found"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    return "not a regular file (a device, FIFO or socket)"


def unfit_input(path, max_bytes):
    """None if `path` is a regular file of at most `max_bytes`, else why not (one phrase):
    what a reader checks before it reads a file the user named."""
    why = not_regular(path)
    if why is None and os.stat(path).st_size > max_bytes:
        why = f"larger than {max_bytes >> 20} MiB"
    return why


def require_file(path, what=""):
    """Raise FileMissingError (exit 3) unless `path` is a regular file; `what` ends the
    message ('--swap valve')."""
    why = not_regular(path)
    if why is not None:
        raise FileMissingError(f"{path}: {why}" + (f" ({what})" if what else ""))
