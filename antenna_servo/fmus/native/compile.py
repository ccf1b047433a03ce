"""Compile the native FMI layer (fmus/native/*.c) and describe the Python runtime it was built for.

`compile_library(out_dir, fmi)` builds `fmi2_python.so` (FMI 2.0) or `fmi3_python.so` (FMI 3.0:
the same runtime, core and state over fmi3_python.c) with the machine's C compiler (`$CC`,
default gcc) against this interpreter's headers; `runtime_file()` is the text of `python.cfg`, which the
build puts beside the library in every FMU: the libpython to load, its home, the prefix and
executable of the environment (the venv), and the module search path (stdlib, lib-dynload,
site-packages) of the interpreter that built the FMU.
"""
import os
import shlex
import subprocess
import sys
import sysconfig
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: the version-neutral sources (the child process's side included), then each FMI edition's
#: functions
SOURCES = ("python_runtime.c", "fmu_core.c", "fmu_calls.c", "child_core.c", "child_serve.c")
EDITIONS = {"2": "fmi2_python.c", "3": "fmi3_python.c"}
#: the child process's executable (a host on another Python version runs the block there),
#: put beside the library in every FMU
CHILD = "python_child"
CFLAGS = ("-std=c11", "-O2", "-g0", "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra",
          "-Wno-unused-parameter", "-Wno-missing-field-initializers", "-Wno-format-truncation", "-Werror")
# no Python symbol may be linked (every one is resolved at run time), and the library stays
# mapped after dlclose: a host thread or Python object may still point into it
# (stripped, sources named relative to this folder: the same bytes wherever it is built)
LDFLAGS = ("-shared", "-s", "-Wl,--no-undefined", "-Wl,-z,nodelete", "-ldl", "-lpthread", "-lm")


class CompileError(RuntimeError):
    """The C compiler failed (its output is the message)."""


def adapter_header(path):
    """Write fmi2_adapter.py as a C string constant (the library executes it)."""
    text = (HERE / "fmi2_adapter.py").read_text()
    body = "".join(f'"{line}"\n' for line in
                   text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n\n").splitlines())
    path.write_text("/* generated from fmi2_adapter.py by fmus/native/compile.py */\n"
                    f"static const char ADAPTER_SOURCE[] =\n{body};\n")


def library_path():
    """The shared libpython this interpreter runs on."""
    libdir = sysconfig.get_config_var("LIBDIR")
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    path = Path(libdir or "") / (name or "")
    if not path.is_file() or ".so" not in path.name:
        raise CompileError(f"this Python ({sys.executable}) has no shared libpython "
                           f"(looked for {path}); build Python with --enable-shared")
    return path


def search_path():
    """This interpreter's stdlib, lib-dynload and site-packages folders, in sys.path order."""
    keep = []
    for p in sys.path:
        if not p or not Path(p).exists():
            continue
        if (p.endswith(".zip") or "site-packages" in p or p.endswith("lib-dynload")
                or Path(p, "os.py").is_file()):
            if p not in keep:
                keep.append(p)
    return keep


def runtime_file():
    lines = ["# Python runtime of this FMU's native layer (written by fmus.build).",
             "# Replace it, or point FMU_PYTHON_CONFIG at a file of the same form, to use",
             "# another Python of the same major.minor version.",
             f"library={library_path()}",
             f"home={sys.base_prefix}",
             f"prefix={sys.prefix}",
             f"executable={sys.executable}"]
    lines += [f"path={p}" for p in search_path()]
    return "\n".join(lines) + "\n"


def compile_library(out_dir, fmi="2"):
    """Build fmi<fmi>_python.so (FMI edition "2" or "3") and, beside it, the child executable
    (CHILD) into out_dir; return the library's path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    adapter_header(out_dir / "adapter_source.h")
    out = out_dir / f"fmi{fmi}_python.so"
    cc = shlex.split(os.environ.get("CC", "gcc"))
    cmd = [*cc, *CFLAGS, "-I.", f"-Ifmi{fmi}", f"-I{out_dir.resolve()}",
           f"-I{sysconfig.get_paths()['include']}", *SOURCES, EDITIONS[fmi],
           "-o", str(out.resolve()), *LDFLAGS]
    child = [*cc, *CFLAGS, "child_main.c", "-o", str((out_dir / CHILD).resolve()), "-s", "-ldl"]
    for command in (cmd, child):
        proc = subprocess.run(command, capture_output=True, text=True, cwd=HERE)
        if proc.returncode != 0:
            raise CompileError(f"{' '.join(command)}\n{proc.stderr.strip()}")
    return out
