"""A sandbox in which no Python exists: bubblewrap with every Python prefix, the venv and the
site-packages covered by empty tmpfs, and every libpython and python executable file
replaced by an empty file (/dev/null).  The rest of the file system is the machine's."""
import glob
import shutil
import site
import sys
import sysconfig
from pathlib import Path

#: folders where a Python installation or its packages may live on a Linux machine
FOLDER_GLOBS = ("/usr/lib/python3*", "/usr/local/lib/python3*", "/usr/lib/python2*",
                "/usr/local/lib/python2*", "/root/.pyenv", "/root/.local/share/uv",
                "/root/.local/lib/python3*", "/opt/python*", "/opt/conda", "/usr/share/python*")
#: files that are a Python runtime or start one
FILE_GLOBS = ("/usr/lib/x86_64-linux-gnu/libpython*", "/usr/lib/libpython*",
              "/usr/local/lib/libpython*", "/usr/bin/python*", "/usr/local/bin/python*",
              "/usr/bin/pypy*")


def hidden_folders():
    """Every folder to cover: the globs, this interpreter's prefixes, its venv, its site-packages."""
    found = {p for g in FOLDER_GLOBS for p in glob.glob(g) if Path(p).is_dir()}
    found |= {sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix,
              sysconfig.get_paths()["stdlib"], sysconfig.get_paths()["purelib"],
              *site.getsitepackages()}
    found = {str(Path(p).resolve()) for p in found if p and Path(p).is_dir()
             and Path(p).resolve() not in (Path("/"), Path("/usr"), Path("/usr/local"))}
    # an outer folder covers the inner ones
    return sorted(p for p in found if not any(q != p and p.startswith(q + "/") for q in found))


def hidden_files(folders):
    files = {str(Path(f).resolve()) for g in FILE_GLOBS for f in glob.glob(g)}
    return sorted(f for f in files if Path(f).is_file()
                  and not any(f.startswith(d + "/") for d in folders))


def command():
    """The argument list that runs a command in the sandbox (append the command)."""
    bwrap = shutil.which("bwrap")
    if bwrap is None:
        raise RuntimeError("bubblewrap (bwrap) is needed for the sandbox without Python "
                           "(Debian package bubblewrap; .ci/tools.sh installs it)")
    folders = hidden_folders()
    args = [bwrap, "--dev-bind", "/", "/"]
    for f in hidden_files(folders):
        args += ["--ro-bind", "/dev/null", f]
    for d in folders:
        args += ["--tmpfs", d]
    return args + ["--", "env", "-i"]
