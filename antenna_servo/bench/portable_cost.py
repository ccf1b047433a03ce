"""What portability costs: the portable FMUs (build/portable/fmus, carrying their Python
runtime) against the lean ones (build/fmus), and the child process that runs an instance for a
host on another Python version (fmus/native/child_core.c).

* Start-up: wall time of the first fmi2Instantiate in a fresh process and of a second one
  after it, per block, in three hosts: a C host without Python (bench/startup_host.c, `env -i`:
  the lean FMU starts the build's libpython, the portable one the runtime it carries), fmpy on
  this Python (the build's version: the FMU joins the host's interpreter), and fmpy on Python
  3.13 (bench/other_python.py: every instance starts a child process).
* Per step (set inputs + doStep 1 ms + get outputs, fmu_step_cost's raw ctypes loop): wall
  time, best of --repeats runs, lean and portable in process and through the child; and
  callgrind instructions: in process per block (counters zeroed and dumped around each block's
  loop), and for the child path the six blocks' loops in one host, host and children together
  (callgrind --trace-children), as the difference of a run of 2M and of M steps (what a run
  pays once cancels).  Callgrind counts user-space instructions only: the child path's system
  calls and process switches (two per call) show in the wall time alone.

Usage: python -m antenna_servo.bench.portable_cost [--fmus build/fmus]
       [--portable build/portable/fmus] [--steps N] [--repeats R] [--callgrind-steps M]
       [--no-callgrind]
"""
import argparse
import json
import re
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from fmpy import read_model_description

from antenna_servo.bench import fmu_step_cost as steps
from antenna_servo.bench.other_python import NoOtherPython, venv_python
from antenna_servo.fmus.native.compile import HERE as NATIVE

BLOCKS = steps.BLOCKS

STARTUP = """
import json, sys, time
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
folder = extract(path)
seconds, keep = [], []
for i in range(2):
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, instanceName=f"i{i}",
                    modelIdentifier=md.coSimulation.modelIdentifier)
    t0 = time.perf_counter()
    fmu.instantiate()
    seconds.append(time.perf_counter() - t0)
    keep.append(fmu)
print("RESULT " + json.dumps(seconds))
"""


def startup_host(folder):
    """Compile bench/startup_host.c into folder; its path."""
    exe = Path(folder) / "startup_host"
    subprocess.run(["gcc", "-O2", f"-I{NATIVE / 'fmi2'}", str(Path(__file__).with_name("startup_host.c")),
                    "-o", str(exe), "-ldl"], check=True, capture_output=True, text=True)
    return exe


def startup_without_python(exe, fmu, folder):
    """[first, second] fmi2Instantiate seconds of `fmu` in the C host, no environment."""
    import zipfile
    zipfile.ZipFile(fmu).extractall(folder)
    md = read_model_description(str(fmu))
    proc = subprocess.run(["env", "-i", str(exe), str(folder), md.coSimulation.modelIdentifier,
                           md.guid, "2"], capture_output=True, text=True, timeout=600)
    for line in proc.stdout.splitlines():
        if line.startswith("SECONDS "):
            return [float(x) for x in line.split()[1:]]
    raise RuntimeError((proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1])


def startup_in(python, fmu):
    """[first, second] fmi2Instantiate seconds of `fmu` in fmpy on `python`."""
    proc = subprocess.run([str(python), "-c", STARTUP, str(fmu)], capture_output=True, text=True,
                          timeout=600)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError((proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1])


def print_startup(kinds, other):
    print("Start-up of an instance (fmi2Instantiate wall time, ms: first in a fresh process / a "
          "second one after it)")
    hosts = [("no Python", None), ("fmpy " + sys.version.split()[0], sys.executable)]
    if other:
        hosts.append(("fmpy 3.13 (child)", other))
    print(f"  {'block':<11}" + "".join(f"{f'{h} {k}':>28}" for h, _ in hosts for k in kinds))
    with tempfile.TemporaryDirectory() as tmp:
        exe = startup_host(tmp)
        for block in BLOCKS:
            row = f"  {block:<11}"
            for host, python in hosts:
                for kind, folder in kinds.items():
                    fmu = Path(folder) / f"{block}.fmu"
                    try:
                        if python is None:
                            first, later = startup_without_python(exe, fmu, Path(tmp) / f"{kind}_{block}")
                        else:
                            first, later = startup_in(python, fmu)
                        row += f"{f'{first * 1e3:.0f} / {later * 1e3:.0f}':>28}"
                    except Exception as exc:      # noqa: BLE001 - one failing cell must not stop the table
                        row += f"{'failed':>28}"
                        print(f"  ({block} {host} {kind}: {exc})", file=sys.stderr)
            print(row, flush=True)


def child_instructions(python, folder, n):
    """Instructions per step of the six blocks' loops, host and child processes together."""
    totals = []
    for count in (n, 2 * n):
        code = steps.script(BLOCKS, steps.FMPY_OPEN + steps.RAW_LOOP, folder, count,
                            "\nKEEP = []\nfor b, f in zip(BLOCKS, FMUS):\n    prepare(b, f)()\n"
                            # freed: each child then exits by itself and writes its profile
                            "for fmu in KEEP:\n    fmu.fmi2FreeInstance(fmu.component)\n"
                            "print('RESULT {}')\n")
        with tempfile.TemporaryDirectory() as tmp:
            cmd = ["valgrind", "--tool=callgrind", "--trace-children=yes",
                   f"--callgrind-out-file={tmp}/cg.%p", str(python), "-c", textwrap.dedent(code)]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3600,
                                  cwd=steps.ROOT, env={"OPENBLAS_NUM_THREADS": "1",
                                                       "PATH": "/usr/bin:/bin",
                                                       "FMU_PYTHON_CHILD_TIMEOUT": "3600"})
            if "RESULT" not in proc.stdout:
                raise RuntimeError((proc.stderr.strip().splitlines() or ["callgrind failed"])[-1])
            total = 0
            for part in Path(tmp).glob("cg.*"):
                m = re.search(r"^(?:summary|totals): (\d+)", part.read_text(errors="replace"), re.M)
                total += int(m.group(1)) if m else 0
            totals.append(total)
    return (totals[1] - totals[0]) / n


def print_steps(kinds, other, args):
    print(f"\nPer step (set inputs + doStep 1 ms + get outputs), wall time in us, best of "
          f"{args.repeats} x {args.steps} steps")
    cases = [(f"{k} in process", steps.FMI_CASE, f, sys.executable) for k, f in kinds.items()]
    if other:
        cases += [(f"{k} child", steps.FMPY_OPEN + steps.RAW_LOOP, f, other) for k, f in kinds.items()]
    print(f"  {'block':<11}" + "".join(f"{name:>22}" for name, _, _, _ in cases))
    totals = {}
    for block in BLOCKS:
        row = f"  {block:<11}"
        for name, case, folder, python in cases:
            try:
                t = steps.run(steps.script([block], case, folder, args.steps, steps.TIMED,
                                           args.repeats), python=python)["per_step"]
                totals[name] = totals.get(name, 0.0) + t
                row += f"{t * 1e6:22.2f}"
            except Exception as exc:      # noqa: BLE001
                row += f"{'failed':>22}"
                print(f"  ({block} {name}: {exc})", file=sys.stderr)
        print(row, flush=True)
    print(f"  {'all six':<11}" + "".join(f"{totals.get(name, float('nan')) * 1e6:22.2f}"
                                         for name, _, _, _ in cases))
    if args.no_callgrind or not steps.callgrind_available():
        return
    n = args.callgrind_steps
    print(f"\nInstructions per step (callgrind, {n} steps)")
    print(f"  {'block':<11}" + "".join(f"{k + ' Ir':>14}{k + ' in FMU':>16}" for k in kinds))
    ir = {}
    for kind, folder in kinds.items():
        try:
            counts = steps.instructions(steps.script(BLOCKS, steps.FMI_CASE, folder, n,
                                                     steps.UNDER_CALLGRIND))
            ir[kind] = {b: c / n for b, c in counts.items()}
        except Exception as exc:      # noqa: BLE001
            print(f"  ({kind} callgrind: {exc})", file=sys.stderr)
    for block in (*BLOCKS, "all six"):
        row = f"  {block:<11}"
        for kind in kinds:
            table = ir.get(kind, {})
            for key, width in ((block, 14), (block + " in FMU", 16)):
                if block == "all six":
                    value = sum(table.get(b + key[len(block):], float("nan")) for b in BLOCKS)
                else:
                    value = table.get(key, float("nan"))
                row += f"{value:{width}.0f}"
        print(row)
    if other:
        for kind, folder in kinds.items():
            try:
                total = child_instructions(other, folder, n)
                print(f"  all six, {kind} through the child (host and child processes): "
                      f"{total:.0f} per step")
            except Exception as exc:      # noqa: BLE001
                print(f"  ({kind} child callgrind: {exc})", file=sys.stderr)


def main(argv=None):
    parser = argparse.ArgumentParser(description="Portable against lean FMUs, and the child path")
    parser.add_argument("--fmus", default="build/fmus", help="the lean FMUs")
    parser.add_argument("--portable", default="build/portable/fmus", help="the portable FMUs")
    steps.add_measure_options(parser, 1000)
    parser.add_argument("--no-startup", action="store_true")
    args = parser.parse_args(argv)
    kinds = {"lean": args.fmus, "portable": args.portable}
    try:
        other = venv_python()
    except NoOtherPython as exc:
        print(f"  (no child path: {exc})")
        other = None
    if not args.no_startup:
        print_startup(kinds, other)
    print_steps(kinds, other, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
