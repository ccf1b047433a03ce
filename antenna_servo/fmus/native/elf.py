"""What a shared library asks of the machine: its needed libraries and the glibc it needs.

Read with binutils' readelf and glibc's ldd (both come with the C compiler the build needs).
"""
import re
import shutil
import subprocess
from pathlib import Path

#: libraries of glibc itself: present on every Linux machine the FMUs can run on
GLIBC_LIBS = frozenset({"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1",
                        "libutil.so.1", "ld-linux-x86-64.so.2", "libresolv.so.2"})


class ElfError(RuntimeError):
    """A tool the inspection needs is missing or failed."""


def _run(tool, *args):
    if shutil.which(tool) is None:
        raise ElfError(f"{tool} is needed to inspect shared libraries (binutils / libc-bin)")
    proc = subprocess.run([tool, *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise ElfError(f"{tool} {' '.join(args)}: {proc.stderr.strip() or 'failed'}")
    return proc.stdout


def needed(path):
    """DT_NEEDED names of a shared library."""
    return re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", _run("readelf", "-dW", str(path)))


def resolved(path):
    """{needed name: file} as the dynamic loader of this machine resolves them."""
    found = {}
    for line in _run("ldd", str(path)).splitlines():
        m = re.match(r"\s*(\S+) => (/\S+)", line)
        if m:
            found[m.group(1)] = Path(m.group(2))
    return found


def glibc_needed(path):
    """The highest GLIBC_x.y symbol version a library requires, as (x, y); (2, 2) if none."""
    versions = re.findall(r"Name: GLIBC_(\d+)\.(\d+)", _run("readelf", "-VW", str(path)))
    return max([(int(a), int(b)) for a, b in versions], default=(2, 2))


def stripped_copy(path, out):
    """`path` without its symbol tables (the code is untouched), written to `out`."""
    _run("strip", "--strip-unneeded", "-o", str(out), str(path))
    return Path(out)
