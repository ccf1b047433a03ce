"""Cost of one communication step of each block: our native layer, pythonfmu's stock binary,
and the block's physics alone.

One step = set the block's inputs, doStep 1 ms, get its outputs (fmpy's raw ctypes calls,
preallocated arrays): what a master pays per block per step.  "physics" runs the block's own
work without FMI: its FMU class in Python, inputs set as attributes, advance() and
update_outputs() (and the on-demand outputs' getters).  A moving excitation makes limiters,
friction events and sampling take their usual paths.

Two measures per case, each in a fresh interpreter:
* wall time per step, best of --repeats runs of --steps steps (it drifts on a shared machine);
* instructions per step under valgrind's callgrind (they repeat exactly): all six blocks in one
  interpreter; callgrind's counters are zeroed before each block's measured loop and dumped,
  named, after it (client requests from bench/callgrind_marks.c, compiled here with gcc), so a
  dump counts the loop alone (--callgrind-steps steps).  Of these, "in FMU" are the
  instructions inside the FMU's own functions (libffi's ffi_call, inclusive: everything the
  three calls run once they reach the FMU's library); the rest is the host's (the loop and
  ctypes), the same for both binaries.

Usage: python -m antenna_servo.bench.fmu_step_cost [--steps N] [--repeats R] [--callgrind-steps M]
       [--fmus build/fmus] [--stock build/fmus_stock] [--no-callgrind]
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from antenna_servo.fmus.blocks import NAMES

ROOT = Path(__file__).resolve().parents[2]     # the checkout
BLOCKS = NAMES
EXCITATION = {
    "controller": "[round(3 * math.sin(3 * t)), 1e-5]",
    "dac": "[0.01 * math.sin(30 * t)]",
    "amplifier": "[0.1 * math.sin(5 * t), 2 * math.sin(7 * t)]",
    "valve": "[0.5 * math.sin(9 * t)]",
    "motor": "[8 * math.sin(6.28 * t), 3 * math.sin(2 * t)]",
    "structure": "[20 * math.sin(3 * t), 0.0]",
}
H = 1e-3

# A case as a script: prepare(block, fmu) returns the block's measured loop (STEPS steps).
COMMON = """
import ctypes, json, math, sys, time, zipfile, tempfile
from pathlib import Path
H = {h!r}
EXCITE = {excite}
"""

# How an instance is opened: open_fmu(block, path) -> (fmpy slave, input vrs, Real output vrs,
# what to keep alive).  FMI_OPEN through the project's FMI layer; FMPY_OPEN with fmpy alone (for
# an interpreter that has fmpy and nothing of this project: bench/portable_cost.py).
FMI_OPEN = """
from antenna_servo.fmi.instance import open_instance

def open_fmu(block, fmu_path):
    instance = open_instance(fmu_path, "bench_" + block, logging_on=False)
    ins = [v.vr for v in instance.info.inputs]
    outs = [v.vr for v in instance.info.outputs if v.type == "Real"]
    return instance.fmu, ins, outs, instance
"""

FMPY_OPEN = """
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def open_fmu(block, fmu_path):
    md = read_model_description(fmu_path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu_path), instanceName="bench_" + block,
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outs = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]
    return fmu, ins, outs, fmu
"""

RAW_LOOP = """
def prepare(block, fmu_path):
    inputs = [EXCITE[block](k * H) for k in range(STEPS)]   # precomputed: not measured
    fmu, ins, outs, keep = open_fmu(block, fmu_path)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    in_vr = (ctypes.c_uint * len(ins))(*ins)
    out_vr = (ctypes.c_uint * len(outs))(*outs)
    in_val = (ctypes.c_double * len(ins))()
    out_val = (ctypes.c_double * len(outs))()
    # raw C functions without argtypes (as the orchestrator's hot path calls them)
    c = ctypes.c_void_p(fmu.component)
    set_real, get_real, do_step = (fmu.dll[f] for f in ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep"))
    h, true = ctypes.c_double(H), ctypes.c_int(1)
    n_in, n_out = ctypes.c_size_t(len(ins)), ctypes.c_size_t(len(outs))
    KEEP.append(keep)
    done = [0]                   # steps of earlier repeats: time goes on

    def loop():
        k0 = done[0]
        for k in range(STEPS):
            for i, x in enumerate(inputs[k]):
                in_val[i] = x
            set_real(c, in_vr, n_in, in_val)
            do_step(c, ctypes.c_double((k0 + k) * H), h, true)
            get_real(c, out_vr, n_out, out_val)
        done[0] += STEPS
    return loop
"""
FMI_CASE = FMI_OPEN + RAW_LOOP

PHYSICS_CASE = """
import importlib

def prepare(block, fmu_path):
    inputs = [EXCITE[block](k * H) for k in range(STEPS)]
    folder = tempfile.mkdtemp()
    zipfile.ZipFile(fmu_path).extractall(folder)
    resources = str(Path(folder) / "resources")
    sys.path.insert(0, resources)
    module = importlib.import_module((Path(resources) / "slavemodule.txt").read_text().strip())
    from pythonfmu import Fmi2Slave
    cls = max((c for c in vars(module).values() if isinstance(c, type) and issubclass(c, Fmi2Slave)),
              key=lambda c: len(c.__mro__))
    slave = cls(instance_name="bench", resources=resources)
    slave.exit_initialization_mode()
    names = list(slave._inputs)
    advance, update, getters = slave.advance, slave.update_outputs, slave._output_getters
    done = [0]

    def loop():
        k0 = done[0]
        for k in range(STEPS):
            for name, x in zip(names, inputs[k]):
                setattr(slave, name, x)
            advance((k0 + k) * H, H)
            update()
            for g in getters:
                g()
        done[0] += STEPS
    return loop
"""

TIMED = """
KEEP = []
loop = prepare(BLOCKS[0], FMUS[0])
best = min((lambda t0: (loop(), time.perf_counter() - t0)[1])(time.perf_counter())
           for _ in range(REPEATS))
print("RESULT " + json.dumps({"per_step": best / STEPS}))
"""

UNDER_CALLGRIND = """
KEEP = []
MARKS = ctypes.CDLL(MARKS_LIB)
for block, fmu in zip(BLOCKS, FMUS):
    loop = prepare(block, fmu)
    MARKS.bench_zero()
    loop()
    MARKS.bench_dump(block.encode())
print("RESULT {}")
"""


def script(blocks, case, folder, steps, tail, repeats=1):
    fmus = [str(Path(folder) / f"{b}.fmu") for b in blocks]
    head = (f"BLOCKS = {list(blocks)!r}\nFMUS = {fmus!r}\nSTEPS = {steps}\n"
            f"REPEATS = {repeats}\n")
    excite = "{" + ", ".join(f"{b!r}: lambda t: {EXCITATION[b]}" for b in blocks) + "}"
    return head + COMMON.format(h=H, excite=excite) + case + tail


def run(code, timeout=900, python=sys.executable):
    proc = subprocess.run([str(python), "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError((proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1])


def callgrind_available():
    """valgrind and its headers (the marks library includes valgrind/callgrind.h) are installed."""
    return shutil.which("valgrind") is not None and \
        Path("/usr/include/valgrind/callgrind.h").is_file()


def marks_library(folder):
    """Compile bench/callgrind_marks.c into folder; its path."""
    lib = Path(folder) / "libcallgrind_marks.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", str(Path(__file__).resolve().parent / "callgrind_marks.c"),
                    "-o", str(lib)], check=True, capture_output=True, text=True)
    return lib


def instructions(code, timeout=3600, root=ROOT, options=(), env=None):
    """{block: instructions of its measured loop} of `code` (UNDER_CALLGRIND) under callgrind
    (with `options`), run in the source tree `root` with `env` added, and '<block> in FMU'
    (inside_fmu)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cg.out"
        code = f"MARKS_LIB = {str(marks_library(tmp))!r}\n" + textwrap.dedent(code)
        cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", *options,
               sys.executable, "-c", code]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=root,
                              env={"OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin",
                                   **{k: os.environ[k] for k in ("ANTENNA_SERVO_CACHE", "HOME")
                                      if k in os.environ}, **(env or {})})
        if "RESULT" not in proc.stdout:
            raise RuntimeError((proc.stderr.strip().splitlines() or ["callgrind failed"])[-1])
        counts = {}
        for part in Path(tmp).glob("cg.out.*"):
            text = part.read_text(errors="replace")
            trigger = re.search(r"^desc: Trigger: Client Request: (\S+)", text, re.M)
            summary = re.search(r"^summary: (\d+)", text, re.M)
            if trigger and summary:
                counts[trigger.group(1)] = int(summary.group(1))
                counts[trigger.group(1) + " in FMU"] = inside_fmu(part)
        return counts


def inside_fmu(part):
    """Instructions of a callgrind dump spent inside foreign functions (ffi_call, inclusive)."""
    proc = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(part)],
                          capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        m = re.match(r"\s*([\d,]+)\s.*:ffi_call\s", line)
        if m:
            return int(m.group(1).replace(",", ""))
    return float("nan")


def add_measure_options(parser, callgrind_steps):
    """--steps, --repeats, --callgrind-steps and --no-callgrind (this module's and
    portable_cost's)."""
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--callgrind-steps", type=int, default=callgrind_steps)
    parser.add_argument("--no-callgrind", action="store_true")


def main(argv=None):
    parser = argparse.ArgumentParser(description="Per-block step cost: native, stock, physics")
    parser.add_argument("--fmus", default="build/fmus", help="FMUs with our native layer")
    parser.add_argument("--stock", default="build/fmus_stock", help="FMUs with pythonfmu's binary")
    add_measure_options(parser, 2000)
    args = parser.parse_args(argv)
    use_cg = not args.no_callgrind and callgrind_available()
    cases = (("physics", PHYSICS_CASE, args.fmus), ("native", FMI_CASE, args.fmus),
             ("stock", FMI_CASE, args.stock))
    print(f"Per-block step (set inputs + doStep {H * 1e3:g} ms + get outputs): wall time best of "
          f"{args.repeats} x {args.steps} steps"
          + (f"; instructions per step from callgrind over {args.callgrind_steps} steps" if use_cg
             else ""))
    head = f"  {'block':<11}" + "".join(f"{n + ' us':>11}" for n, _, _ in cases) + f"{'stock/nat':>10}"
    if use_cg:
        head += "".join(f"{n + ' Ir':>12}" for n, _, _ in cases)
        head += f"{'native FMU':>11}{'stock FMU':>11}{'stock/nat':>10}"
    print(head)
    n = args.callgrind_steps
    ir = {}
    if use_cg:
        for name, case, folder in cases:
            try:
                counts = instructions(script(BLOCKS, case, folder, n, UNDER_CALLGRIND))
                ir[name] = {b: c / n for b, c in counts.items()}
            except Exception as exc:      # noqa: BLE001 - one case failing must not stop the table
                print(f"  ({name} callgrind: {exc})", file=sys.stderr)
    totals = {}

    def cell(table, key, width):
        return f"{table[key]:{width}.0f}" if key in table else f"{'failed':>{width}}"

    for block in BLOCKS:
        row = f"  {block:<11}"
        cost = {}
        for name, case, folder in cases:
            try:
                cost[name] = run(script([block], case, folder, args.steps, TIMED,
                                        args.repeats))["per_step"]
                row += f"{cost[name] * 1e6:11.2f}"
            except Exception as exc:      # noqa: BLE001
                row += f"{'failed':>11}"
                print(f"  ({block} {name}: {exc})", file=sys.stderr)
        row += f"{cost['stock'] / cost['native']:10.2f}" if {"stock", "native"} <= set(cost) \
            else f"{'':>10}"
        for k, v in cost.items():
            totals[k] = totals.get(k, 0.0) + v
        if use_cg:
            row += "".join(cell(ir.get(name, {}), block, 12) for name, _, _ in cases)
            row += cell(ir.get("native", {}), block + " in FMU", 11)
            row += cell(ir.get("stock", {}), block + " in FMU", 11)
            if block in ir.get("stock", {}) and block in ir.get("native", {}):
                row += f"{ir['stock'][block] / ir['native'][block]:10.2f}"
            for name in ir:
                for key in (block, block + " in FMU"):
                    if key in ir[name]:
                        suffix = " in FMU" if key != block else ""
                        totals[name + " Ir" + suffix] = totals.get(name + " Ir" + suffix, 0.0) + \
                            ir[name][key]
        print(row, flush=True)
    nan = float("nan")
    row = f"  {'all six':<11}" + "".join(f"{totals.get(n, nan) * 1e6:11.2f}" for n, _, _ in cases)
    row += f"{totals.get('stock', nan) / totals.get('native', nan):10.2f}"
    if use_cg:
        row += "".join(f"{totals.get(n + ' Ir', nan):12.0f}" for n, _, _ in cases)
        row += f"{totals.get('native Ir in FMU', nan):11.0f}{totals.get('stock Ir in FMU', nan):11.0f}"
        row += f"{totals.get('stock Ir', nan) / totals.get('native Ir', nan):10.2f}"
    print(row)
    print("  (physics: the block's Python work without FMI; us: wall time per step; Ir: "
          "instructions per step; FMU: of those, inside the FMU's functions)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
