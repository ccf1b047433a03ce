"""The archive cache: extracted archives that are what their hash says whenever they are used.

Extracted archives live in one cache folder, named by the archive's SHA-256, so they survive
the process and nothing is left in the temporary directory by a run that succeeds, fails, is
interrupted or is killed.  The folder is `$ANTENNA_SERVO_CACHE`, else
`$XDG_CACHE_HOME/antenna-servo/archives`, else `~/.cache/antenna-servo/archives`; where none of
these can be written, `$TMPDIR/antenna-servo-<uid>` (the same rules; a killed run leaves no
folder of its own there), and only where that cannot be used either a per-process temporary
folder removed at exit.

Trust:
* the cache folder must be owned by this user and writable by no one else (nor its parent,
  unless that is sticky like /tmp); otherwise CacheError, one line, before anything is read
  from it (a shared cache would run code another user planted);
* every entry `<digest>/` has its manifest `<digest>.manifest` (JSON: the SHA-256 and size of
  every file), written by the process that extracted it.  Each use verifies the entry against
  its manifest (every file present with its hash, no other file): an entry edited, added to or
  without a manifest is extracted again from the archive.  Measured: 18 ms for the servo's
  package and its six FMUs (138 files, 1.6 MB);
* a process that uses an entry holds a shared lock (flock) on its manifest until it exits.

Trimming (to `$ANTENNA_SERVO_CACHE_MAX_MB`, default 2048, least recently used first) removes only
what it can prove its own: an entry with its manifest, whose lock it can take exclusively (no
live process uses it) and which nobody touched for CACHE_GRACE_S; and half-made extractions
(`.antenna-servo-*.partial`, with our marker inside) older than an hour.  Nothing else in the
folder is touched, whatever its name.
"""
import atexit
import fcntl
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
import time
from pathlib import Path

from .archive import _named, safe_extract
from .errors import CacheError, FileMissingError
from .files import require_file

CACHE_GRACE_S = 600.0
_STALE_PARTIAL_S = 3600.0
_PREFIX = ".antenna-servo-"
_MARKER = ".antenna-servo-extraction"       # inside a partial folder: it is ours
_DIGEST = re.compile(r"^[0-9a-f]{64}$")

_CACHE = {}     # (resolved path, size, mtime_ns) -> digest, in this process
_LOCKS = {}     # digest -> open manifest file holding our shared lock
_ROOT = None


def _unsafe(folder):
    """Why `folder` (which exists) is not safe as a cache, or None."""
    st = os.lstat(folder)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        return "is not a folder (a link or a file)"
    if st.st_uid != os.geteuid():
        return f"is owned by another user (uid {st.st_uid})"
    if st.st_mode & 0o022:
        return f"can be written by other users (mode {stat.S_IMODE(st.st_mode):o})"
    parent = os.stat(Path(folder).parent)
    if parent.st_mode & 0o002 and not parent.st_mode & stat.S_ISVTX:
        return "is in a folder anyone can write to and rename it in"
    return None


def _usable(root, created):
    """True if `root` can hold the cache (made 0700 here if it did not exist); CacheError if
    it exists and is not safe."""
    try:
        existed = root.exists()
        if not existed:
            os.makedirs(root.parent, exist_ok=True)
            os.mkdir(root, 0o700)
        why = _unsafe(root)
        if why is not None:
            if not existed:
                return False
            raise CacheError(f"archive cache {root}: {why}; refused (make it yours and not "
                             f"writable by others: chmod go-w, or set ANTENNA_SERVO_CACHE)")
        probe = Path(tempfile.mkdtemp(prefix=_PREFIX + "probe-", dir=root))
        probe.rmdir()
        return True
    except OSError:
        return False


def cache_root():
    """The extraction cache folder (checked and created on first use)."""
    global _ROOT
    if _ROOT is not None:
        return _ROOT
    env = os.environ.get("ANTENNA_SERVO_CACHE")
    if env:
        root = Path(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = Path(base) / "antenna-servo" / "archives"
    if not _usable(root, True):
        root = Path(tempfile.gettempdir()) / f"antenna-servo-{os.geteuid()}"
        try:
            ok = _usable(root, True)
        except CacheError:          # someone else's folder of that name: not ours to use
            ok = False
        if not ok:
            root = Path(tempfile.mkdtemp(prefix="antenna_servo_"))
            atexit.register(shutil.rmtree, root, True)
    _ROOT = root
    return root


def cache_max_bytes():
    try:
        return int(float(os.environ.get("ANTENNA_SERVO_CACHE_MAX_MB", "2048")) * (1 << 20))
    except ValueError:
        return 2048 << 20


# ---------------------------------------------------------------------- manifests
def _hash_file(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _files(folder):
    """{relative path: full path} of every file below `folder` (links count as files)."""
    out = {}
    for dirpath, dirs, files in os.walk(folder):
        for name in files + [d for d in dirs if os.path.islink(os.path.join(dirpath, d))]:
            full = os.path.join(dirpath, name)
            out[os.path.relpath(full, folder)] = full
    return out


def _manifest_of(folder):
    return {rel: [os.lstat(full).st_size, _hash_file(full)] for rel, full in _files(folder).items()}


def _matches(folder, manifest):
    """True if `folder` holds exactly the files of `manifest`, each with its size and hash."""
    try:
        found = _files(folder)
        if set(found) != set(manifest):
            return False
        for rel, (size, digest) in manifest.items():
            st = os.lstat(found[rel])
            if not stat.S_ISREG(st.st_mode) or st.st_size != size or _hash_file(found[rel]) != digest:
                return False
        return True
    except OSError:
        return False


def _manifest_path(root, digest):
    return root / f"{digest}.manifest"


def _read_manifest(root, digest):
    try:
        data = json.loads(_manifest_path(root, digest).read_text(encoding="utf-8"))
        return data["files"] if data.get("archive") == digest else None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _hold(root, digest):
    """Take (once per process) a shared lock on the entry's manifest: it is in use."""
    if digest in _LOCKS:
        return
    try:
        f = open(_manifest_path(root, digest), "rb")
        fcntl.flock(f.fileno(), fcntl.LOCK_SH)
        _LOCKS[digest] = f
    except OSError:
        pass


# ---------------------------------------------------------------------- extraction
def _install(root, digest, fill):
    """fill(folder) makes the entry's files; they become `root/digest` with its manifest,
    replacing whatever was there."""
    partial = Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{digest[:16]}-", suffix=".partial", dir=root))
    try:
        (partial / _MARKER).write_text(digest)
        content = partial / "content"
        content.mkdir()
        fill(content)
        manifest = _manifest_of(content)
        tmp = partial / "manifest"
        tmp.write_text(json.dumps({"archive": digest, "files": manifest}), encoding="utf-8")
        folder = root / digest
        if os.path.lexists(folder):           # tampered or unverified: set it aside
            stale = Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{digest[:16]}-", suffix=".partial",
                                          dir=root))
            (stale / _MARKER).write_text(digest)
            try:
                os.rename(folder, stale / "content")
            except OSError:
                pass
            shutil.rmtree(stale, ignore_errors=True)
        os.replace(tmp, _manifest_path(root, digest))
        try:
            os.rename(content, folder)
        except OSError:          # another process put a verified copy in first
            if not _matches(folder, manifest):
                raise
    finally:
        shutil.rmtree(partial, ignore_errors=True)


def _digest(archive):
    try:
        return _hash_file(archive)
    except OSError as exc:
        raise FileMissingError(f"{archive}: cannot be read ({exc.strerror or exc})") from None


def extract_once(archive):
    """The cache folder of `archive`, verified against its manifest (extracted, or extracted
    again, when it is missing, has no manifest or differs from it)."""
    archive = Path(archive)
    require_file(archive)
    st = archive.stat()
    key = (str(archive.resolve()), st.st_size, st.st_mtime_ns)
    digest = _CACHE.get(key) or _digest(archive)
    folder = _verified(digest, lambda content: safe_extract(archive, content))
    _CACHE[key] = digest
    return _named(folder, archive)


def _verified(digest, fill):
    """The cache folder `digest`, verified against its manifest, made by fill(folder) when it
    is missing, has no manifest or differs from it; held by this process."""
    root = cache_root()
    folder = root / digest
    manifest = _read_manifest(root, digest)
    if manifest is None or not _matches(folder, manifest):
        _install(root, digest, fill)
        _trim(root, keep=folder)
    else:
        _touch(folder)
    _hold(root, digest)
    return folder


def built_once(recipe, build):
    """The cache folder of a build (compiled host code) described by the text `recipe` (its
    sources and commands): build(folder) makes the files once; later uses verify them
    against the manifest, and build again when they differ."""
    return _verified(hashlib.sha256(recipe.encode("utf-8")).hexdigest(), build)


def extract_bytes(data, digest=None):
    """Extract an archive given as bytes (e.g. a package sent to a worker) into the cache;
    return the folder.  The bytes pass through one partial file in the cache folder."""
    digest = digest or hashlib.sha256(data).hexdigest()
    root = cache_root()
    manifest = _read_manifest(root, digest)
    if manifest is not None and _matches(root / digest, manifest):
        _touch(root / digest)
        _hold(root, digest)
        return root / digest
    fd, tmp = tempfile.mkstemp(prefix=f"{_PREFIX}bytes-{digest[:16]}-", suffix=".partial", dir=root)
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
    for full in _files(folder).values():
        try:
            total += os.lstat(full).st_size
        except OSError:
            pass
    return total


def _ours_partial(path):
    """A half-made extraction of ours: our prefix, and our marker inside (or our byte file)."""
    name = path.name
    if not (name.startswith(_PREFIX) and name.endswith(".partial")):
        return False
    if name.startswith(_PREFIX + "bytes-"):
        return path.is_file() and not path.is_symlink()
    return path.is_dir() and not path.is_symlink() and (path / _MARKER).is_file()


def _trim(root, keep):
    """Remove stale partial extractions of ours and the least recently used entries of ours
    over the bound, never one a live process holds (module docstring)."""
    now = time.time()
    entries = []
    try:
        names = os.listdir(root)
    except OSError:
        return
    for name in names:
        path = root / name
        try:
            mtime = path.lstat().st_mtime
        except OSError:
            continue
        if _ours_partial(path):
            if now - mtime > _STALE_PARTIAL_S:     # left by a process killed mid-extraction
                if path.is_dir():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
            continue
        if _DIGEST.match(name) and path.is_dir() and not path.is_symlink() \
                and _manifest_path(root, name).is_file():
            entries.append((mtime, path, _size(path)))
    total = sum(s for _, _, s in entries)
    limit = cache_max_bytes()
    for mtime, path, size in sorted(entries):
        if total <= limit:
            break
        if path == keep or now - mtime < CACHE_GRACE_S or path.name in _LOCKS:
            continue
        if _remove_unused(root, path.name):
            total -= size


def _remove_unused(root, digest):
    """Remove entry `digest` if no process holds its manifest's lock; True if removed."""
    try:
        f = open(_manifest_path(root, digest), "rb")
    except OSError:
        return False
    with f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:           # in use by a live process
            return False
        stale = Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{digest[:16]}-", suffix=".partial", dir=root))
        (stale / _MARKER).write_text(digest)
        try:
            os.rename(root / digest, stale / "content")
            os.unlink(_manifest_path(root, digest))
        except OSError:
            pass
        shutil.rmtree(stale, ignore_errors=True)
    return True
