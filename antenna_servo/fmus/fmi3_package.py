"""Package a staged servo block as an FMI 3.0 co-simulation FMU (pythonfmu writes FMI 2.0 only).

    modelDescription.xml                 fmi3_description.py, from the block's declarations
    binaries/x86_64-linux/<id>.so        the FMI 3.0 native layer (fmus/native/fmi3_python.c)
    binaries/x86_64-linux/python_child   the child process's executable (native/compile.py CHILD)
    binaries/x86_64-linux/python.cfg     the Python runtime it starts (as in the FMI 2.0 edition)
    resources/                           the staged sources, slavemodule.txt, the data files

The block is instantiated once here, from the staged files (the build has dropped any module
of the same names from sys.modules), to read its declarations; the native adapter finds it at
run time the same way (resources/slavemodule.txt).
"""
import sys
from pathlib import Path

from antenna_servo.fmi.archive import read_entries, write_zip
from antenna_servo.fmus.fmi3_description import model_description
from antenna_servo.fmus.native.compile import CHILD
from antenna_servo.fmus.native.fmi2_adapter import load_class

PLATFORM = "binaries/x86_64-linux"


def describe(staged):
    """(model identifier, modelDescription bytes) of the block staged at `staged` (its script)."""
    resources = str(staged.parent)
    (staged.parent / "slavemodule.txt").write_text(staged.stem + "\n")
    try:
        block = load_class(resources)(instance_name="describe", resources=resources,
                                      visible=False)
        return block.modelName, model_description(block, block.modelName)
    finally:
        sys.path[:] = [p for p in sys.path if p != resources]


def package(staged, extras, out_file, library, runtime):
    """Write the FMI 3.0 FMU of the staged script `staged` (with its `extras`) to out_file."""
    identifier, description = describe(staged)
    entries = [("modelDescription.xml", description),
               (f"{PLATFORM}/{identifier}.so", Path(library).read_bytes()),
               (f"{PLATFORM}/{CHILD}", Path(library).with_name(CHILD).read_bytes()),
               (f"{PLATFORM}/python.cfg", runtime.encode()),
               ("resources/slavemodule.txt", (staged.parent / "slavemodule.txt").read_bytes())]
    entries += [(f"resources/{p.name}", p.read_bytes()) for p in [staged, *extras]]
    write_zip(out_file, entries)


def add_runtime(out_file, runtime, files):
    """Make a built FMI 3.0 FMU portable: `files` {name under the platform folder: bytes} and
    the runtime file that points at them."""
    entries = [(n, d) for n, d in read_entries(out_file) if n != f"{PLATFORM}/python.cfg"]
    entries += [(f"{PLATFORM}/python.cfg", runtime.encode())]
    entries += [(f"{PLATFORM}/{n}", d) for n, d in files.items()]
    write_zip(out_file, entries)
