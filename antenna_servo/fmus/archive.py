"""FMU archives written reproducibly: sorted entries, one fixed timestamp, fixed permissions."""
import zipfile
from pathlib import Path


def read_entries(path):
    """[(name, bytes)] of an archive's files."""
    with zipfile.ZipFile(path) as z:
        return [(i.filename, z.read(i)) for i in z.infolist() if not i.filename.endswith("/")]


def write_zip(path, entries):
    """Write [(name, bytes)] to `path` (replaced atomically), sorted, dated 1980-01-01."""
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for name, data in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zout.writestr(info, data)
    tmp.replace(path)
