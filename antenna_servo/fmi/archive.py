"""Safe extraction of .ssp and .fmu archives into one bounded, shared cache.

An entry is refused (UnsafeArchiveError) if its name is absolute, has a drive
letter, contains a '..' component, is a symbolic link, is flagged UTF-8 but is not, or
uses a compression method zipfile cannot read; an archive whose entries would
unpack to more than MAX_TOTAL_BYTES, or any entry to more than MAX_RATIO times
its compressed size (a zip bomb), is refused before anything is written.

Extracted archives live in a cache folder named by the archive's SHA-256, so
they survive the process and nothing is left in the temporary directory by a
run that succeeds, fails, is interrupted or is killed (`kill -9`).  The cache
is `$ANTENNA_SERVO_CACHE`, else `$XDG_CACHE_HOME/antenna-servo/archives`, else
`~/.cache/antenna-servo/archives`.  Each process that extracts trims it to at
most CACHE_MAX_BYTES (`$ANTENNA_SERVO_CACHE_MAX_MB`, default 2048) by removing
the least recently used entries that no process has used for CACHE_GRACE_S.
An entry is made in a folder of its own and renamed into place when complete,
so concurrent processes never see half an archive.  If no cache folder can be
written, a per-process temporary folder is used and removed at exit.
"""
import atexit
import hashlib
import os
import re
import shutil
import stat
import tempfile
import time
import zipfile
from pathlib import Path, PurePosixPath

from .errors import CorruptFileError, FileMissingError, UnsafeArchiveError
from .files import require_file

#: an archive may unpack to at most this many bytes in all
MAX_TOTAL_BYTES = 4 << 30
#: and no entry to more than this many times its compressed size
MAX_RATIO = 200
#: entries smaller than this are not checked for their ratio (tiny files compress well)
RATIO_FLOOR = 1 << 20
CACHE_GRACE_S = 600.0
_STALE_PARTIAL_S = 3600.0

_CACHE = {}     # (resolved path, size, mtime_ns) -> extraction folder, in this process
_ROOT = None
_ORIGIN = {}    # extraction folder (as text) -> the archive it came from, as the user named it


def cache_root():
    """The extraction cache folder (created on first use)."""
    global _ROOT
    if _ROOT is not None:
        return _ROOT
    env = os.environ.get("ANTENNA_SERVO_CACHE")
    if env:
        root = Path(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = Path(base) / "antenna-servo" / "archives"
    try:
        root.mkdir(parents=True, exist_ok=True)
        probe = Path(tempfile.mkdtemp(prefix=".probe-", dir=root))
        probe.rmdir()
    except OSError:
        root = Path(tempfile.mkdtemp(prefix="antenna_servo_"))
        atexit.register(shutil.rmtree, root, True)
    _ROOT = root
    return root


def cache_max_bytes():
    try:
        return int(float(os.environ.get("ANTENNA_SERVO_CACHE_MAX_MB", "2048")) * (1 << 20))
    except ValueError:
        return 2048 << 20


def check_entry(name, archive):
    """Raise UnsafeArchiveError if the zip entry `name` could escape its folder."""
    normalized = name.replace("\\", "/")
    parts = PurePosixPath(normalized).parts
    if normalized.startswith("/") or (parts and ":" in parts[0]) or ".." in parts:
        raise UnsafeArchiveError(f"{archive}: zip entry '{name}' would escape the extraction folder")
    if "\x00" in name:
        raise UnsafeArchiveError(f"{archive}: zip entry {name!r} has a NUL character in its name")


def _check_infos(zf, archive):
    total = 0
    for info in zf.infolist():
        check_entry(info.filename, archive)
        if stat.S_ISLNK(info.external_attr >> 16):
            raise UnsafeArchiveError(f"{archive}: zip entry '{info.filename}' is a symbolic link")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2,
                                      zipfile.ZIP_LZMA):
            raise CorruptFileError(f"{archive}: zip entry '{info.filename}' uses compression method "
                                   f"{info.compress_type}, which cannot be read (use deflate)")
        if info.flag_bits & 0x1:
            raise CorruptFileError(f"{archive}: zip entry '{info.filename}' is encrypted")
        if info.file_size > RATIO_FLOOR and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise UnsafeArchiveError(f"{archive}: zip entry '{info.filename}' would expand "
                                     f"{info.file_size / max(info.compress_size, 1):.0f}-fold "
                                     f"(limit {MAX_RATIO}): refused as a zip bomb")
        total += info.file_size
        if total > MAX_TOTAL_BYTES:
            raise UnsafeArchiveError(f"{archive}: entries would unpack to more than "
                                     f"{MAX_TOTAL_BYTES >> 20} MiB: refused")
    return zf.infolist()


def safe_extract(archive, target):
    """Extract `archive` into `target` after checking every entry."""
    archive = Path(archive)
    require_file(archive)
    try:
        with zipfile.ZipFile(archive) as zf:
            infos = _check_infos(zf, archive)
            target = Path(target)
            target.mkdir(parents=True, exist_ok=True)
            root = target.resolve()
            for info in infos:
                dest = (target / info.filename).resolve()
                if root != dest and root not in dest.parents:   # belt and braces
                    raise UnsafeArchiveError(f"{archive}: zip entry '{info.filename}' would escape "
                                             "the extraction folder")
                if info.is_dir():
                    dest.mkdir(parents=True, exist_ok=True)
                    continue
                dest.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(info) as src, open(dest, "wb") as out:
                    shutil.copyfileobj(src, out)     # zipfile checks each entry's size and CRC
    except zipfile.BadZipFile as exc:
        raise CorruptFileError(f"{archive}: not a valid zip archive ({exc})") from None
    except UnicodeDecodeError:        # a name flagged UTF-8 that is not
        raise CorruptFileError(f"{archive}: a zip entry's name is not valid UTF-8") from None
    except NotImplementedError as exc:
        raise CorruptFileError(f"{archive}: cannot be extracted ({exc})") from None
    except (OSError, EOFError, zipfile.LargeZipFile, ValueError, RuntimeError) as exc:
        if isinstance(exc, FileNotFoundError) and not archive.exists():
            raise FileMissingError(f"{archive}: file not found") from None
        raise CorruptFileError(f"{archive}: cannot be extracted ({exc})") from None
    return target


def _digest(archive):
    h = hashlib.sha256()
    with open(archive, "rb") as f:
        while True:
            chunk = f.read(1 << 20)
            if not chunk:
                break
            h.update(chunk)
    return h.hexdigest()


def extract_once(archive):
    """Extract `archive` into the cache (once per content); return the folder."""
    archive = Path(archive)
    require_file(archive)
    st = archive.stat()
    key = (str(archive.resolve()), st.st_size, st.st_mtime_ns)
    folder = _CACHE.get(key)
    if folder is not None and folder.is_dir():
        return _named(folder, archive)
    try:
        digest = _digest(archive)
    except OSError as exc:
        raise FileMissingError(f"{archive}: cannot be read ({exc.strerror or exc})") from None
    root = cache_root()
    folder = root / digest
    if folder.is_dir():
        _touch(folder)
    else:
        partial = Path(tempfile.mkdtemp(prefix=f".{digest[:16]}-", suffix=".partial", dir=root))
        try:
            safe_extract(archive, partial)
            try:
                os.rename(partial, folder)
            except OSError:          # another process finished the same archive first
                if not folder.is_dir():
                    raise
                shutil.rmtree(partial, ignore_errors=True)
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            raise
        _trim(root, keep=folder)
    _CACHE[key] = folder
    return _named(folder, archive)


def _named(folder, archive):
    for name in {str(folder), str(folder.resolve())}:
        _ORIGIN[name] = str(archive)
    return folder


def public(text):
    """`text` with extraction folders named by their archives: a path inside one becomes
    '<member> in <archive>' (nested: 'modelDescription.xml in resources/valve.fmu in
    servo.ssp'), so no message shows the cache or a temporary folder."""
    for _ in range(8):                   # archives inside archives: a few levels at most
        before = text
        for folder in sorted(_ORIGIN, key=len, reverse=True):
            pattern = re.escape(folder) + r"(?:/([^\s'\"(),;:]+))?"
            text = re.sub(pattern, lambda m, f=folder: f"{m.group(1)} in {_ORIGIN[f]}"
                          if m.group(1) else _ORIGIN[f], text)
        if text == before:
            break
    return text


def extract_bytes(data, digest=None):
    """Extract an archive given as bytes (e.g. a package sent to a worker) into the cache;
    return the folder.  The bytes pass through one partial file in the cache folder."""
    digest = digest or hashlib.sha256(data).hexdigest()
    folder = cache_root() / digest
    if folder.is_dir():
        _touch(folder)
        return folder
    fd, tmp = tempfile.mkstemp(prefix=f".{digest[:16]}-", suffix=".partial", dir=cache_root())
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        return extract_once(tmp)
    finally:
        os.unlink(tmp)


def _touch(folder):
    try:
        os.utime(folder)
    except OSError:
        pass


def _size(folder):
    total = 0
    for dirpath, _, files in os.walk(folder):
        for f in files:
            try:
                total += os.lstat(os.path.join(dirpath, f)).st_size
            except OSError:
                pass
    return total


def _trim(root, keep):
    """Remove stale partial extractions and the least recently used entries over the bound."""
    now = time.time()
    entries = []
    try:
        names = os.listdir(root)
    except OSError:
        return
    for name in names:
        path = root / name
        try:
            mtime = path.stat().st_mtime
        except OSError:
            continue
        if name.endswith(".partial"):
            if now - mtime > _STALE_PARTIAL_S:     # left by a process killed mid-extraction
                if path.is_dir():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
            continue
        if path.is_dir() and len(name) == 64:
            entries.append((mtime, path, _size(path)))
    total = sum(s for _, _, s in entries)
    limit = cache_max_bytes()
    for mtime, path, size in sorted(entries):
        if total <= limit:
            break
        if path == keep or now - mtime < CACHE_GRACE_S:
            continue
        shutil.rmtree(path, ignore_errors=True)
        total -= size


def is_zip(path):
    return zipfile.is_zipfile(path) if os.path.isfile(path) else False
