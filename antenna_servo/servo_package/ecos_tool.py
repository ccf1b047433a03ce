"""ecos's own command-line tool, runnable as shipped in the ecospy wheel.

    python -m antenna_servo.servo_package.ecos_tool simulate --path servo/resources/engines/az \\
        --stepSize 0.001 --stopTime 10 --parameterSet az --logLevel err
    antenna-servo ecos-tool ...          (the same)

ecospy 0.7.2 ships `binaries/ecos` and `binaries/proxyfmu` without execute permission, and
`ecos` links against libtbb.so.12, which PyPI's `tbb` wheel installs outside the loader's path.
So the two binaries are copied once, executable, into the user cache
(`~/.cache/antenna-servo/tools/ecos-<version>/`: the installed package is left as it is) and
`ecos` is started there with the wheel's libtbb folder on LD_LIBRARY_PATH.  Its arguments and
exit code are ecos's own.
"""
import importlib.metadata
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path

TOOLS = ("ecos", "proxyfmu")
EXIT_MISSING = 3


def _cache():
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "antenna-servo" / "tools"


def installed_tools():
    """Folder holding executable copies of ecos and proxyfmu (made on first use)."""
    spec = importlib.util.find_spec("ecospy")     # not imported: that loads ecos's library
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("ecospy")
    version = importlib.metadata.version("ecospy")
    source = Path(spec.submodule_search_locations[0]).resolve() / "binaries"
    dest = _cache() / f"ecos-{version}"
    if all(os.access(dest / t, os.X_OK) for t in TOOLS):
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".ecos-", dir=dest.parent))
    for t in TOOLS:
        shutil.copyfile(source / t, stage / t)
        (stage / t).chmod(0o755)
    try:
        stage.rename(dest)            # atomic: a concurrent first use sees all or nothing
    except OSError:                   # another process was first
        shutil.rmtree(stage, ignore_errors=True)
    return dest


def command(argv):
    """(executable, argv, environment) that run ecos with `argv`."""
    from .engines import tbb_library
    exe = installed_tools() / "ecos"
    env = dict(os.environ)
    tbb = tbb_library()
    if tbb is not None:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(
            p for p in (str(tbb.parent), env.get("LD_LIBRARY_PATH")) if p)
    return str(exe), [str(exe), *argv], env


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        exe, args, env = command(argv)
    except ImportError:
        print("ecos-tool: error: ecospy is not installed (pip install \"antenna-servo[engines]\")",
              file=sys.stderr)
        return EXIT_MISSING
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(exe, args, env)         # ecos's exit code is the process's


if __name__ == "__main__":
    sys.exit(main())
