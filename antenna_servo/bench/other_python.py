"""A host on another Python version than the build's: a Python 3.13 venv with fmpy and
libcosimpy, made once (under a lock) in the archive cache folder (fmi.cache.cache_root).

The interpreter is pyenv's (/root/.pyenv/versions/3.13.*, part of the machine image) or a
python3.13 on PATH; the packages (PACKAGES, the versions pyproject pins) come from PyPI.  Used
by `make bench` (bench/portable_cost.py) and by tests/test_other_python.py.
"""
import fcntl
import glob
import shutil
import subprocess
from pathlib import Path

from antenna_servo.fmi.cache import cache_root

PACKAGES = ("fmpy==0.3.32", "libcosimpy==0.0.6")
VERSION = "3.13"


class NoOtherPython(RuntimeError):
    """No Python 3.13 interpreter on this machine."""


def interpreter():
    """The Python 3.13 executable (NoOtherPython names where it looked)."""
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
