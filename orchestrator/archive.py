"""Safe extraction of .ssp and .fmu archives, each extracted once per process.

An entry is refused (UnsafeArchiveError) if its name is absolute, has a
drive letter, contains a '..' component, or is a symbolic link, since any of
these could write outside the extraction folder.  Extraction folders live in
one temporary directory that is removed when the process exits.
"""
import atexit
import os
import shutil
import stat
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

from .errors import CorruptFileError, FileMissingError, UnsafeArchiveError

_ROOT = None
_CACHE = {}   # (resolved path, size, mtime_ns) -> extraction folder


def _root():
    global _ROOT
    if _ROOT is None:
        _ROOT = Path(tempfile.mkdtemp(prefix="orchestrator_"))
        atexit.register(shutil.rmtree, _ROOT, True)
    return _ROOT


def check_entry(name, archive):
    """Raise UnsafeArchiveError if the zip entry `name` could escape its folder."""
    normalized = name.replace("\\", "/")
    parts = PurePosixPath(normalized).parts
    if normalized.startswith("/") or (parts and ":" in parts[0]) or ".." in parts:
        raise UnsafeArchiveError(f"{archive}: zip entry '{name}' would escape the extraction folder")


def safe_extract(archive, target):
    """Extract `archive` into `target` after checking every entry."""
    archive = Path(archive)
    if not archive.is_file():
        raise FileMissingError(f"{archive}: file not found")
    try:
        with zipfile.ZipFile(archive) as zf:
            infos = zf.infolist()
            for info in infos:
                check_entry(info.filename, archive)
                if stat.S_ISLNK(info.external_attr >> 16):
                    raise UnsafeArchiveError(f"{archive}: zip entry '{info.filename}' is a symbolic link")
            bad = zf.testzip()
            if bad is not None:
                raise CorruptFileError(f"{archive}: zip entry '{bad}' is corrupt (CRC mismatch)")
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
                    shutil.copyfileobj(src, out)
    except zipfile.BadZipFile as exc:
        raise CorruptFileError(f"{archive}: not a valid zip archive ({exc})") from None
    except (OSError, EOFError, zipfile.LargeZipFile) as exc:
        if isinstance(exc, FileNotFoundError) and not archive.exists():
            raise FileMissingError(f"{archive}: file not found") from None
        raise CorruptFileError(f"{archive}: cannot be extracted ({exc})") from None
    return target


def extract_once(archive):
    """Extract `archive` (once per process and file version); return the folder."""
    archive = Path(archive)
    if not archive.is_file():
        raise FileMissingError(f"{archive}: file not found")
    st = archive.stat()
    key = (str(archive.resolve()), st.st_size, st.st_mtime_ns)
    folder = _CACHE.get(key)
    if folder is None or not folder.is_dir():
        folder = Path(tempfile.mkdtemp(prefix=archive.stem + "_", dir=_root()))
        try:
            safe_extract(archive, folder)
        except Exception:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        _CACHE[key] = folder
    return folder


def clear_cache():
    """Forget (and delete) all extraction folders; FMUs must not be loaded from them."""
    for folder in _CACHE.values():
        shutil.rmtree(folder, ignore_errors=True)
    _CACHE.clear()


def is_zip(path):
    return zipfile.is_zipfile(path) if os.path.isfile(path) else False
