"""Build the six block FMUs into build/fmus/<block>.fmu.

Each FMU carries its script, its physics module and private copies of the
shared glue (fmu_glue.py, lti.py) renamed <block>_glue.py and <block>_lti.py:
pythonfmu imports every FMU's modules into the host's one interpreter by
module name, so a shared name would let one FMU (or a hardware variant) run
another's copy.  The archive is written with sorted entries and fixed
timestamps so that building twice gives the same bytes.

Binary (--binary): `native` (default) puts our own FMI 2.0 layer, compiled here from
fmus/native/ with gcc, in binaries/linux64/ with python.cfg beside it (the Python runtime it
was built against: see fmus/native/python_runtime.c); `stock` keeps the binary pythonfmu ships,
for comparison.

--portable (native binary only) makes FMUs that carry their Python runtime in
binaries/linux64/python/ (libpython, the stdlib modules and packages the block loads: see
fmus/native/runtime_bundle.py) with a python.cfg that points there, so they run on a machine
that has no Python.  Without it the FMUs are lean: python.cfg names the build's venv
(for development on this machine).

Usage: python -m antenna_servo.fmus.build [--out build/fmus] [--binary native|stock] [--portable] [block ...]
"""
import argparse
import re
import sys
import tempfile
import zipfile
from pathlib import Path

from pythonfmu.builder import FmuBuilder

from antenna_servo.fmus.blocks import BLOCKS, VARIANTS
from antenna_servo.fmus.native.compile import CHILD, CompileError, compile_library, runtime_file
from antenna_servo.fmus.native.elf import ElfError
from antenna_servo.fmus.native.runtime_bundle import BundleError, bundle

ROOT = Path(__file__).resolve().parent
COMMON = ("fmu_glue", "lti")



def vendor(source_text, prefix):
    """Point imports of the shared modules at the FMU's private copies."""
    for name in COMMON:
        source_text = re.sub(rf"^from {name} import", f"from {prefix}_{name.split('_')[-1]} import",
                             source_text, flags=re.M)
    return source_text


def private_name(prefix, common):
    return f"{prefix}_{common.split('_')[-1]}.py"


def stage(prefix, script, modules, stage_dir):
    """Copy the FMU's sources into stage_dir with vendored imports; return (script, extras)."""
    stage_dir.mkdir(parents=True, exist_ok=True)
    extras = []
    for path in [script, *modules]:
        target = stage_dir / path.name
        target.write_text(vendor(path.read_text(), prefix))
        if path != script:
            extras.append(target)
    for common in COMMON:
        target = stage_dir / private_name(prefix, common)
        target.write_text(vendor((ROOT / "common" / f"{common}.py").read_text(), prefix))
        extras.append(target)
    return stage_dir / script.name, extras


def normalize_zip(path, native=None, extra=None):
    """Rewrite an archive with sorted entries and a fixed timestamp; with `native` (library
    path, runtime file text) its binaries are replaced by our own native layer; `extra`
    {name under binaries/linux64/: bytes} is added beside it."""
    with zipfile.ZipFile(path) as zin:
        entries = [(info.filename, zin.read(info)) for info in zin.infolist()
                   if not info.filename.endswith("/")]
    if native is not None:
        library, runtime = native
        stock = [n for n, _ in entries if n.startswith("binaries/linux64/") and n.endswith(".so")]
        entries = [(n, d) for n, d in entries if not n.startswith("binaries/")]
        entries += [(stock[0], Path(library).read_bytes()),
                    (f"binaries/linux64/{CHILD}", Path(library).with_name(CHILD).read_bytes()),
                    ("binaries/linux64/python.cfg", runtime.encode())]
        entries += [(f"binaries/linux64/{n}", d) for n, d in (extra or {}).items()]
    entries.sort()
    tmp = path.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zout.writestr(info, data)
    tmp.replace(path)


_NATIVE = {}


def native_binary():
    """(library, runtime file text) of our native layer, compiled once per process."""
    if not _NATIVE:
        out = Path(tempfile.mkdtemp(prefix="fmi2_native_"))
        _NATIVE["lib"] = (compile_library(out), runtime_file())
    return _NATIVE["lib"]


def portable(out_file):
    """Make the built (lean) FMU at out_file carry the Python runtime its block loads."""
    library, _ = native_binary()
    with tempfile.TemporaryDirectory(prefix="fmu_trace_") as tmp:
        folder = Path(tmp) / out_file.stem
        with zipfile.ZipFile(out_file) as z:
            z.extractall(folder)
        files, runtime = bundle([folder], library)
    normalize_zip(out_file, (library, runtime), files)


def build_fmu(script, modules, out_file, prefix=None, binary="native", carry_runtime=False):
    """Build one FMU from a script and its modules (paths), vendoring the shared glue;
    `binary` is "native" (our layer) or "stock" (pythonfmu's); `carry_runtime` makes it
    portable (native only)."""
    script, modules = Path(script), [Path(m) for m in modules]
    prefix = prefix or script.stem
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fmu_{prefix}_") as tmp:
        staged, extras = stage(prefix, script, modules, Path(tmp) / prefix)
        FmuBuilder.build_FMU(staged, dest=out_file, project_files=extras,
                             needsExecutionTool="false", canGetAndSetFMUstate="true",
                             canSerializeFMUstate="true")
        sys.path[:] = [p for p in sys.path if not p.startswith(tmp)]
    normalize_zip(out_file, native_binary() if binary == "native" else None)
    if carry_runtime:
        portable(out_file)
    return out_file


def main(argv=None, prog=None):
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/fmus", help="output folder")
    parser.add_argument("--binary", choices=("native", "stock"), default="native",
                        help="FMI layer: our native library (default) or pythonfmu's stock binary")
    parser.add_argument("--portable", action="store_true",
                        help="carry the Python runtime in each FMU (runs where no Python is)")
    parser.add_argument("blocks", nargs="*", choices=[[], *BLOCKS, *VARIANTS],
                        help="blocks or variants to build (all)")
    args = parser.parse_args(argv)
    if args.portable and args.binary != "native":
        parser.error("--portable needs --binary native")
    for name in args.blocks or [*BLOCKS, *VARIANTS]:
        block = BLOCKS.get(name) or VARIANTS[name]
        out = Path(args.out) / (f"{name}.fmu" if name in BLOCKS else f"variants/{name}.fmu")
        try:
            path = build_fmu(ROOT / block.script, [ROOT / m for m in block.modules], out,
                             binary=args.binary, carry_runtime=args.portable)
        except CompileError as exc:
            print(f"fmus.build: the native layer did not compile: {exc}", file=sys.stderr)
            return 2
        except (BundleError, ElfError) as exc:
            print(f"fmus.build: {name}: the runtime could not be collected: {exc}", file=sys.stderr)
            return 2
        print(f"built {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
