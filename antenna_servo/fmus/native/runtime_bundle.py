"""The Python runtime a portable FMU carries, and the runtime file that points at it.

`bundle(fmu_dirs)` returns ({archive name: bytes}, python.cfg text) for binaries/linux64/:

    python/lib/libpython3.X.so.1.0   the build interpreter's libpython, stripped (so are the
                                     stdlib's extension modules; the wheels' are as installed)
    python/lib/pythonXY.zip          the stdlib modules the blocks load, compiled (stored: no
                                     zlib is needed to read it)
    python/lib/lib-dynload/          the stdlib extension modules the blocks load
    python/lib/<lib>.so.N            system libraries those need beyond glibc (preloaded)
    python/site-packages/            the third-party packages the blocks load (whole, tests left
                                     out; scipy: its traced subpackages) and their .libs folders

Which modules are loaded is traced (runtime_trace.py) by running the extracted FMUs' Python side
in an isolated build interpreter.  Modules are carried compiled only (unchecked-hash .pyc in
the source's place: valid wherever and whenever the archive is extracted, nothing to compile
at start-up).  Paths in the runtime file are relative
to its folder; `glibc` and `cpu` state what the carried binaries need (checked before loading).
"""
import importlib.util
import json
import py_compile
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from . import elf
from .compile import library_path

HERE = Path(__file__).resolve().parent
ROOT = "python"
#: _hashlib needs the machine's OpenSSL: left out, hashlib then uses these built-in hashes
LEFT_OUT = {"_hashlib": ("_md5", "_sha1", "_sha256", "_sha512", "_sha3", "_blake2")}
#: never needed at run time in an FMU (build tooling installed in the venv)
SKIP_TOP = {"_distutils_hack", "setuptools", "pip", "pkg_resources", "_pytest", "pytest"}
SKIP_PARTS = {"tests", "__pycache__", "include"}
#: packages carried by subpackage (scipy is 110 MB; the blocks use scipy.linalg)
BY_SUBPACKAGE = {"scipy"}


class BundleError(RuntimeError):
    """The runtime could not be collected (one line)."""


def traced_modules(fmu_dirs):
    """{module name: file} loaded by the FMUs' Python side (runtime_trace.py)."""
    proc = subprocess.run([sys.executable, "-I", str(HERE / "runtime_trace.py"), *map(str, fmu_dirs)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        raise BundleError(f"tracing the FMUs' modules failed: {tail[0]}")
    return {k: v for k, v in json.loads(proc.stdout)["modules"].items() if v}


def _pyc(source, name):
    """Compiled bytes of `source` (unchecked hash pyc), `name` shown in tracebacks."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "m.pyc"
        py_compile.compile(str(source), cfile=str(out), dfile=name, doraise=True,
                           invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
        return out.read_bytes()


def _stdlib_zip(files, stdlib):
    """A stored zip of the compiled stdlib modules `files` (paths under `stdlib`)."""
    import io
    import zipfile
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for path in sorted(files):
            rel = path.relative_to(stdlib).with_suffix(".pyc").as_posix()
            info = zipfile.ZipInfo(rel, date_time=(1980, 1, 1, 0, 0, 0))
            z.writestr(info, _pyc(path, path.relative_to(stdlib).as_posix()))
    return buf.getvalue()


def _package_files(top, stdlib):
    """Every .py of a stdlib top-level module or package (tests left out)."""
    base = stdlib / top
    if base.is_dir():
        return [p for p in base.rglob("*.py") if not SKIP_PARTS & set(p.relative_to(stdlib).parts)]
    return [base.with_suffix(".py")] if base.with_suffix(".py").is_file() else []


def _site_files(modules, site):
    """Files of site-packages to carry: every traced top-level package whole (tests, caches and
    build-time files left out) with its <name>.libs folder; of a package in BY_SUBPACKAGE only
    its top-level files and the traced subpackages.  Whole packages keep FMUs that share one
    interpreter working: a package is imported once, from the first FMU that loads it."""
    chosen = {}
    for name, file in modules.items():
        path = Path(file)
        if site not in path.parents or name.split(".")[0] in SKIP_TOP:
            continue
        rel = path.relative_to(site).parts
        if len(rel) == 1:
            chosen[path] = None
            continue
        top = site / rel[0]
        if rel[0] not in BY_SUBPACKAGE:
            chosen[top] = None
        else:
            chosen.update({p: None for p in top.iterdir() if p.is_file()})
            if len(rel) > 2:
                chosen[top / rel[1]] = None
        libs = site / f"{rel[0]}.libs"
        if libs.is_dir():
            chosen[libs] = None
    files = []
    for path in chosen:
        if path.is_dir():
            files += [p for p in path.rglob("*") if p.is_file()
                      and not SKIP_PARTS & set(p.relative_to(site).parts)]
        else:
            files.append(path)
    return sorted(set(f for f in files if f.suffix not in (".pyi", ".pxd", ".h", ".c", ".a")))


def bundle(fmu_dirs, native_library):
    """({archive name under binaries/linux64/: bytes}, runtime file text) for the FMUs in
    `fmu_dirs` (extracted, lean builds of them); `native_library` is the FMU's binary (its
    glibc needs count too)."""
    modules = traced_modules(fmu_dirs)
    stdlib = Path(sysconfig.get_paths()["stdlib"])
    dynload = Path(sysconfig.get_config_var("DESTSHARED") or stdlib / "lib-dynload")
    site = Path(sysconfig.get_paths()["purelib"])
    ver = f"{sys.version_info[0]}.{sys.version_info[1]}"
    files = {}
    with tempfile.TemporaryDirectory(prefix="runtime_") as tmp:
        tmp = Path(tmp)
        elves = [Path(native_library)]

        def add_elf(name, path, strip=True):
            out = elf.stripped_copy(path, tmp / Path(name).name) if strip else Path(path)
            files[name] = out.read_bytes()
            elves.append(out)

        lib = library_path()
        add_elf(f"{ROOT}/lib/{lib.name}", lib)
        # the stdlib: every traced top-level module or package, whole
        tops = {n.split(".")[0] for n, f in modules.items()
                if stdlib in Path(f).parents and dynload not in Path(f).parents
                and site not in Path(f).parents}
        py = {p for top in tops for p in _package_files(top, stdlib)}
        files[f"{ROOT}/lib/python{ver.replace('.', '')}.zip"] = _stdlib_zip(py, stdlib)
        # extension modules of the stdlib
        ext = {n for n, f in modules.items() if dynload in Path(f).parents}
        for name, instead in LEFT_OUT.items():
            if name in ext:
                ext = (ext - {name}) | set(instead)
        preload = {}
        for name in sorted(ext):
            spec = importlib.util.find_spec(name)
            if spec is None or not spec.origin or dynload not in Path(spec.origin).parents:
                continue
            path = Path(spec.origin)
            add_elf(f"{ROOT}/lib/lib-dynload/{path.name}", path)
            deps = elf.resolved(path)
            for dep in elf.needed(path):
                if dep not in elf.GLIBC_LIBS and not dep.startswith("libpython"):
                    if dep not in deps:
                        raise BundleError(f"{path.name} needs {dep}, which this machine lacks")
                    preload[dep] = deps[dep]
        for dep, path in sorted(preload.items()):
            add_elf(f"{ROOT}/lib/{dep}", path)
        # third-party packages
        for path in _site_files(modules, site):
            rel = path.relative_to(site).as_posix()
            name = f"{ROOT}/site-packages/{rel}"
            if ".so" in path.name:      # as installed: strip breaks patchelf's layout
                add_elf(name, path, strip=False)
            elif path.suffix == ".py":   # compiled only, in the source's place
                files[name[:-3] + ".pyc"] = _pyc(path, rel)
            else:
                files[name] = path.read_bytes()
        glibc = max(elf.glibc_needed(p) for p in elves)
    cfg = ["# Python runtime carried in this FMU (paths relative to this file).",
           f"library={ROOT}/lib/{lib.name}",
           f"home={ROOT}",
           f"prefix={ROOT}"]
    cfg += [f"preload={ROOT}/lib/{dep}" for dep in sorted(preload)]
    cfg += [f"path={ROOT}/lib/python{ver.replace('.', '')}.zip"]
    cfg += [f"path={ROOT}/{folder}" for folder in ("lib/lib-dynload", "site-packages")
            if any(n.startswith(f"{ROOT}/{folder}/") for n in files)]
    cfg += [f"glibc={glibc[0]}.{glibc[1]}"]
    if any(n.startswith(f"{ROOT}/site-packages/numpy/") for n in files):
        cfg += [f"cpu={cpu_level()}"]
    return files, "\n".join(cfg) + "\n"


def cpu_level():
    """The x86-64 level the carried numpy needs (its compiled baseline)."""
    try:
        import numpy
        baseline = [str(b).upper() for b in numpy._core._multiarray_umath.__cpu_baseline__]
    except (ImportError, AttributeError):
        return "x86-64"
    for level in ("X86_V4", "X86_V3", "X86_V2"):
        if level in baseline:
            return "x86-64-v" + level[-1]
    return "x86-64-v2" if "SSE42" in baseline else "x86-64"
