"""Build the six block FMUs into build/fmus/<block>.fmu (FMI 2.0) or, with --fmi 3, build/fmus3/.

Each FMU carries its script, its physics module and private copies of the
shared glue (servo_block.py, the edition's glue, lti.py) renamed <block>_block.py,
<block>_glue.py and <block>_lti.py: the FMUs' modules share the host's one interpreter by
module name, so a shared name would let one FMU (or a hardware variant) run
another's copy.  The FMI 3.0 edition's script and private copies are named <block>3.py,
<block>3_glue.py, ..., so both editions of a block can run in one process (their physics
modules share a name: the same source).  The archive is written with sorted entries and fixed
timestamps so that building twice gives the same bytes.

Editions (--fmi): 2 (default) is written by pythonfmu's builder from the block (fmu_glue.py
adds units, dependencies and the step annotation); 3 is packaged here (fmi3_package.py): the
same block script and physics over fmi3_glue.py, our own modelDescription
(fmi3_description.py), the FMI 3.0 native layer in binaries/x86_64-linux/.

Binary (--binary): `native` (default) puts our own FMI 2.0 layer, compiled here from
fmus/native/ with gcc, in binaries/linux64/ with python.cfg beside it (the Python runtime it
was built against: see fmus/native/python_runtime.c); `stock` keeps the binary pythonfmu ships,
for comparison.

--portable (native binary only) makes FMUs that carry their Python runtime in
binaries/linux64/python/ (libpython, the stdlib modules and packages the block loads: see
fmus/native/runtime_bundle.py) with a python.cfg that points there, so they run on a machine
that has no Python.  Without it the FMUs are lean: python.cfg names the build's venv
(for development on this machine).

Usage: python -m antenna_servo.fmus.build [--out build/fmus] [--fmi 2|3] [--binary native|stock] [--portable] [block ...]
"""
import argparse
import re
import sys
import tempfile
import zipfile
from pathlib import Path

from pythonfmu.builder import FmuBuilder

from antenna_servo.fmus import fmi3_package
from antenna_servo.fmi.archive import read_entries, write_zip
from antenna_servo.fmus.blocks import BLOCKS, VARIANTS
from antenna_servo.fmus.native.compile import CHILD, CompileError, compile_library, runtime_file
from antenna_servo.fmus.native.elf import ElfError
from antenna_servo.fmus.native.runtime_bundle import BundleError, bundle

ROOT = Path(__file__).resolve().parent
COMMON = ("servo_block", "fmu_glue", "lti")
#: the source of the private <block>_glue.py, per FMI edition
GLUE = {"2": "fmu_glue", "3": "fmi3_glue"}



def vendor(source_text, prefix):
    """Point imports of the shared modules at the FMU's private copies."""
    for name in COMMON:
        source_text = re.sub(rf"^from {name} import", f"from {prefix}_{name.split('_')[-1]} import",
                             source_text, flags=re.M)
    return source_text


def private_name(prefix, common):
    return f"{prefix}_{common.split('_')[-1]}.py"


def stage(prefix, script, modules, stage_dir, fmi="2"):
    """Copy the FMU's sources into stage_dir with vendored imports (the glue of FMI edition
    `fmi`); return (script, extras)."""
    stage_dir.mkdir(parents=True, exist_ok=True)
    extras = []
    for path in [script, *modules]:
        # the FMI 3.0 script is the module <prefix>, so that the two editions of one block
        # can run in one process (the FMI 2.0 one is named as pythonfmu names it)
        target = stage_dir / (f"{prefix}.py" if path == script and fmi == "3" else path.name)
        target.write_text(vendor(path.read_text(), prefix))
        if path != script:
            extras.append(target)
    for common in COMMON:
        target = stage_dir / private_name(prefix, common)
        source = GLUE[fmi] if common == "fmu_glue" else common
        target.write_text(vendor((ROOT / "common" / f"{source}.py").read_text(), prefix))
        extras.append(target)
    return stage_dir / (f"{prefix}.py" if fmi == "3" else script.name), extras


def forget_modules(folder):
    """Drop the modules named like the sources in `folder` (a staging folder) from sys.modules:
    a build imports its own staged copies, not those of an FMU the process loaded before (or of
    the other edition), and leaves none behind."""
    for path in Path(folder).rglob("*.py"):
        sys.modules.pop(path.stem, None)


def normalize_zip(path, native=None, extra=None):
    """Rewrite an archive with sorted entries and a fixed timestamp; with `native` (library
    path, runtime file text) its binaries are replaced by our own native layer; `extra`
    {name under binaries/linux64/: bytes} is added beside it."""
    entries = read_entries(path)
    if native is not None:
        library, runtime = native
        stock = [n for n, _ in entries if n.startswith("binaries/linux64/") and n.endswith(".so")]
        entries = [(n, d) for n, d in entries if not n.startswith("binaries/")]
        entries += [(stock[0], Path(library).read_bytes()),
                    (f"binaries/linux64/{CHILD}", Path(library).with_name(CHILD).read_bytes()),
                    ("binaries/linux64/python.cfg", runtime.encode())]
        entries += [(f"binaries/linux64/{n}", d) for n, d in (extra or {}).items()]
    write_zip(path, entries)


_NATIVE = {}


def native_binary(fmi="2"):
    """(library, runtime file text) of our native layer for FMI edition `fmi`, compiled once
    per process."""
    if fmi not in _NATIVE:
        out = Path(tempfile.mkdtemp(prefix=f"fmi{fmi}_native_"))
        _NATIVE[fmi] = (compile_library(out, fmi), runtime_file())
    return _NATIVE[fmi]


def portable(out_file, fmi="2"):
    """Make the built (lean) FMU at out_file carry the Python runtime its block loads."""
    library, _ = native_binary(fmi)
    with tempfile.TemporaryDirectory(prefix="fmu_trace_") as tmp:
        folder = Path(tmp) / out_file.stem
        with zipfile.ZipFile(out_file) as z:
            z.extractall(folder)
        files, runtime = bundle([folder], library)
    if fmi == "2":
        normalize_zip(out_file, (library, runtime), files)
    else:
        fmi3_package.add_runtime(out_file, runtime, files)


def build_fmu(script, modules, out_file, prefix=None, binary="native", carry_runtime=False,
              fmi="2"):
    """Build one FMU from a script and its modules (paths), vendoring the shared glue;
    `binary` is "native" (our layer) or "stock" (pythonfmu's, FMI 2.0 only); `carry_runtime`
    makes it portable (native only); `fmi` is the edition, "2" or "3"."""
    script, modules = Path(script), [Path(m) for m in modules]
    prefix = (prefix or script.stem) + ("3" if fmi == "3" else "")
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fmu_{prefix}_") as tmp:
        staged, extras = stage(prefix, script, modules, Path(tmp) / prefix, fmi)
        forget_modules(tmp)
        if fmi == "3":
            library, runtime = native_binary("3")
            fmi3_package.package(staged, extras, out_file, library, runtime)
        else:
            FmuBuilder.build_FMU(staged, dest=out_file, project_files=extras,
                                 needsExecutionTool="false", canGetAndSetFMUstate="true",
                                 canSerializeFMUstate="true")
        sys.path[:] = [p for p in sys.path if not p.startswith(tmp)]
        forget_modules(tmp)
    if fmi == "2":
        normalize_zip(out_file, native_binary() if binary == "native" else None)
    if carry_runtime:
        portable(out_file, fmi)
    return out_file


def main(argv=None, prog=None):
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="output folder (build/fmus; with --fmi 3, build/fmus3)")
    parser.add_argument("--fmi", choices=("2", "3"), default="2",
                        help="FMI edition: 2.0 (default; fmpy, FMI4j, libcosim, ecos) or 3.0 "
                             "(fmpy, fmi-sim)")
    parser.add_argument("--binary", choices=("native", "stock"), default="native",
                        help="FMI layer: our native library (default) or pythonfmu's stock binary")
    parser.add_argument("--portable", action="store_true",
                        help="carry the Python runtime in each FMU (runs where no Python is)")
    parser.add_argument("blocks", nargs="*", choices=[[], *BLOCKS, *VARIANTS],
                        help="blocks or variants to build (all)")
    args = parser.parse_args(argv)
    if args.portable and args.binary != "native":
        parser.error("--portable needs --binary native")
    if args.fmi == "3" and args.binary != "native":
        parser.error("--fmi 3 needs --binary native (pythonfmu's stock binary is FMI 2.0)")
    args.out = args.out or ("build/fmus3" if args.fmi == "3" else "build/fmus")
    for name in args.blocks or [*BLOCKS, *VARIANTS]:
        block = BLOCKS.get(name) or VARIANTS[name]
        out = Path(args.out) / (f"{name}.fmu" if name in BLOCKS else f"variants/{name}.fmu")
        try:
            path = build_fmu(ROOT / block.script, [ROOT / m for m in block.modules], out,
                             binary=args.binary, carry_runtime=args.portable, fmi=args.fmi)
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
