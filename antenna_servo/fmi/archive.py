"""Safe extraction of .ssp and .fmu archives (the cache they are extracted into: cache.py), and
their reproducible writing (write_zip: the FMU builds and the SSP packages).

An entry is refused (UnsafeArchiveError) if its name is absolute, has a drive
letter, contains a '..' component, is a symbolic link, is flagged UTF-8 but is not,
appears twice, or uses a compression method zipfile cannot read; an archive whose entries would
unpack to more than MAX_TOTAL_BYTES, or any entry to more than MAX_RATIO times
its compressed size (a zip bomb), is refused before anything is written.
`public` names a file inside an extracted archive by the archive, never by its cached copy.
"""
import os
import re
import shutil
import stat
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
_ORIGIN = {}    # extraction folder (as text) -> the archive it came from, as the user named it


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
    seen = set()
    for info in zf.infolist():
        check_entry(info.filename, archive)
        name = info.filename.replace("\\", "/").rstrip("/")
        if name in seen:       # `unzip` and zipfile would disagree on which copy is the file
            raise CorruptFileError(f"{archive}: zip entry '{info.filename}' appears more than once")
        seen.add(name)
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


def extract_once(archive):
    """Extract `archive` into the verified cache (once per content); return the folder."""
    from .cache import extract_once as extract     # the cache stands on this module
    return extract(archive)


def extract_bytes(data, digest=None):
    """Extract an archive given as bytes into the verified cache; return the folder."""
    from .cache import extract_bytes as extract
    return extract(data, digest)


def cache_root():
    from .cache import cache_root as root
    return root()


def is_zip(path):
    return zipfile.is_zipfile(path) if os.path.isfile(path) else False


#: the one timestamp of every entry an archive of ours holds (zip's earliest date)
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def read_entries(path):
    """[(name, bytes)] of an archive's files."""
    with zipfile.ZipFile(path) as z:
        return [(i.filename, z.read(i)) for i in z.infolist() if not i.filename.endswith("/")]


def write_zip(path, entries, first=()):
    """Write [(name, bytes)] to `path` reproducibly: the names of `first` first, the rest
    sorted, each deflated, dated ZIP_DATE, mode 0644; replaced atomically, so a half-written
    archive never stands under the real name.  Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    entries = sorted(entries, key=lambda e: (e[0] not in first, e[0]))
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zout.writestr(info, data)
    tmp.replace(path)
    return path
