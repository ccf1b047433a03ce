"""A host on another Python version than the build's: a venv of Python 3.13 (or 3.11, when
the build's is 3.13) with fmpy and libcosimpy, made once (under a lock) in the archive cache
folder (fmi.cache.cache_root).

The interpreter is pyenv's (/root/.pyenv/versions/<VERSION>.*, part of the machine image) or a
python<VERSION> on PATH; the packages (PACKAGES, the versions pyproject pins) come from PyPI.  Used
by `make bench` (bench/portable_cost.py) and by tests/test_other_python.py.
"""
import fcntl
import glob
import shutil
import subprocess
import sys
from pathlib import Path

from antenna_servo.fmi.cache import cache_root

PACKAGES = ("fmpy==0.3.32", "libcosimpy==0.0.6")
#: the other version: 3.13, or 3.11 for a build on 3.13 (`PYTHON=python3.13 make test`)
VERSION = "3.11" if sys.version_info[:2] == (3, 13) else "3.13"


class NoOtherPython(RuntimeError):
    """No Python VERSION interpreter on this machine."""


def interpreter():
    """The Python VERSION executable (NoOtherPython names where it looked)."""
    found = sorted(glob.glob(f"/root/.pyenv/versions/{VERSION}*/bin/python{VERSION}"))
    found = found or [p for p in [shutil.which(f"python{VERSION}")] if p and "shims" not in p]
    if not found:
        raise NoOtherPython(f"no Python {VERSION} (looked in /root/.pyenv/versions/{VERSION}* "
                            "and on PATH)")
    return found[-1]


def venv_python():
    """The python of the venv with PACKAGES (made on first use)."""
    root = cache_root()
    venv = root / f"python{VERSION}-{'-'.join(p.replace('==', '-') for p in PACKAGES)}"
    exe = venv / "bin" / "python"
    with open(root / f".python{VERSION}-venv.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (venv / "ready").is_file():
            shutil.rmtree(venv, ignore_errors=True)
            subprocess.run([interpreter(), "-m", "venv", str(venv)], check=True)
            subprocess.run([str(exe), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                            *PACKAGES], check=True, timeout=900)
            (venv / "ready").write_text("\n".join(PACKAGES) + "\n")
    return Path(exe)
