"""Run the package in the third-party engines libcosim (libcosimpy) and ecos (ecospy).

    python -m antenna_servo.servo_package.engines libcosim build/antenna_servo.ssp --set az --stop-time 10 \\
        --input controller.position_command=1.797596e-05 --csv results/libcosim_az.csv

prints where it wrote the CSV and the system outputs' last values.  ecos's own command-line
tool is servo_package/ecos_tool.py.

Both engines (libcosim 0.11.2, ecos 0.7.2) reject the default SystemStructure.ssd
(its system-level connections have no startElement/endElement) and ignore
system-level parameter bindings, so they load the engine variant
resources/engines/<set>/SystemStructure.ssd of the extracted package: same
components, connections, units and step annotations, with the set's values as
component-level bindings.  Inputs are set on the component connectors
(controller.position_command, structure.disturbance_torque) before
initialization and held.  The FMUs run inside this Python process, so no
LD_PRELOAD or PYTHONPATH is needed here (docs/ssp.md covers other hosts).

Engines can crash the process (a native fault is not a Python exception):
run this as a subprocess where that matters; the tests do.
"""
import argparse
import ctypes
import csv
import importlib.metadata
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from ..fmi.names import NS, OSP_ANNOTATION
from .topology import SYSTEM_OUTPUTS, engine_ssd_path

# Recorded by default: the five Fig. 9 signals plus what the tests compare on.
DEFAULT_RECORD = tuple(dict.fromkeys(
    [f"{c}.{v}" for c, v, _ in SYSTEM_OUTPUTS.values()]
    + ["structure.encoder_rate", "structure.encoder_counts", "motor.motor_rate", "dac.voltage"]))


class EngineError(RuntimeError):
    """The engine refused the package or a call (one-line reason)."""


def import_ecospy():
    """The ecospy module, with the libtbb.so.12 it links against loaded first.

    ecos's native library needs oneTBB's libtbb.so.12.  PyPI's `tbb` wheel (a pinned test
    dependency) installs it under the environment's lib/, which is not on the loader's path;
    loading it with RTLD_GLOBAL first lets the loader resolve ecos's dependency by its soname,
    without root and without a system package.  A system libtbb12 is used when no wheel is
    installed."""
    tbb = tbb_library()
    if tbb is not None:
        ctypes.CDLL(str(tbb), mode=ctypes.RTLD_GLOBAL)
    import ecospy
    return ecospy


def tbb_library():
    """The libtbb.so.12 of PyPI's `tbb` wheel, or None when it is not installed."""
    try:
        files = importlib.metadata.distribution("tbb").files or []
    except importlib.metadata.PackageNotFoundError:
        files = []
    for f in files:
        if f.name == "libtbb.so.12":
            return Path(f.locate()).resolve()
    return None


def extract(package, dest):
    """Unzip a package, refusing members that would land outside dest."""
    dest = Path(dest).resolve()
    with zipfile.ZipFile(package) as z:
        for name in z.namelist():
            target = (dest / name).resolve()
            if dest not in target.parents and target != dest:
                raise EngineError(f"{package}: member '{name}' points outside the package")
        z.extractall(dest)
    return dest


def variant_dir(root, set_name):
    ssd = Path(root) / engine_ssd_path(set_name)
    if not ssd.is_file():
        raise EngineError(f"no engine variant for parameter set '{set_name}' ({ssd})")
    return ssd.parent


def base_step(ssd_dir):
    """The osp:FixedStepAlgorithm baseStepSize of an SSD [s]."""
    root = ET.parse(Path(ssd_dir) / "SystemStructure.ssd").getroot()
    for ann in root.iterfind("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NS):
        if ann.get("type") == OSP_ANNOTATION:
            algo = ann.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
            if algo is not None:
                return float(algo.get("baseStepSize"))
    raise EngineError(f"{ssd_dir}: no osp:FixedStepAlgorithm in the DefaultExperiment")


def _split(name):
    component, _, variable = name.partition(".")
    if not variable:
        raise EngineError(f"'{name}' is not <component>.<variable>")
    return component, variable


def run_libcosim(ssd_dir, n_steps, inputs, record=DEFAULT_RECORD):
    """n_steps base steps; returns (times [s], {name: values}) after each step.

    No step_size is passed: libcosim takes the SSD's osp:FixedStepAlgorithm."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message

    log_output_level(CosimLogLevel.ERROR)
    try:
        ex = CosimExecution.from_ssp_file(str(ssd_dir))
    except AssertionError:
        raise EngineError(f"libcosim refused {ssd_dir}: {get_last_error_message()}") from None
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {(c, v.name.decode()): v.reference for c, i in index.items()
            for v in ex.slave_variables(i)}

    def ref(name):
        key = _split(name)
        if key not in refs:
            raise EngineError(f"libcosim: no variable '{name}'")
        return index[key[0]], refs[key]

    for name, value in inputs.items():
        if not ex.real_initial_value(*ref(name), float(value)):
            raise EngineError(f"libcosim: cannot set '{name}': {get_last_error_message()}")
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    where = [ref(n) for n in record]
    times, rows = [], []
    for _ in range(n_steps):
        if not ex.step(1):
            raise EngineError(f"libcosim: step failed at t={ex.status().current_time / 1e9}: "
                              f"{get_last_error_message()}")
        times.append(ex.status().current_time / 1e9)
        rows.append([obs.last_real_values(s, [r])[0] for s, r in where])
    return times, dict(zip(record, map(list, zip(*rows))))


def run_ecos(ssd_dir, n_steps, inputs, record=DEFAULT_RECORD, set_name=None):
    """n_steps base steps; returns (times [s], {name: values}) after each step.

    ecos ignores osp:FixedStepAlgorithm and needs the step: it is read from the SSD.
    set_name selects the component-level set (without it ecos applies none)."""
    ecospy = import_ecospy()
    EcosLib, EcosSimulation = ecospy.EcosLib, ecospy.EcosSimulation

    EcosLib.set_log_level("err")
    h = base_step(ssd_dir)
    try:
        sim = EcosSimulation(ssp_path=str(ssd_dir), step_size=h)
    except Exception as exc:          # ecospy raises bare Exception with the engine's text
        raise EngineError(f"ecos refused {ssd_dir}: {exc}") from None
    ids = {n: "::".join(_split(n)) for n in [*inputs, *record]}
    for name, value in inputs.items():
        try:
            sim.set_real(ids[name], float(value))
        except Exception as exc:
            raise EngineError(f"ecos: cannot set '{name}': {exc}") from None
    sim.init(parameter_set=set_name)
    times, rows = [], []
    for _ in range(n_steps):
        sim.step(1)
        times.append(sim.get_time())
        rows.append([sim.get_real(ids[n]) for n in record])
    sim.terminate()
    sim.free()
    return times, dict(zip(record, map(list, zip(*rows))))


def write_csv(path, times, series):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *series])
        for i, t in enumerate(times):
            w.writerow([repr(t), *(repr(v[i]) for v in series.values())])


def main(argv=None):
    parser = argparse.ArgumentParser(description="Run the servo package in libcosim or ecos.")
    parser.add_argument("engine", choices=("libcosim", "ecos"))
    parser.add_argument("package", help=".ssp archive (or an extracted package folder)")
    parser.add_argument("--set", default="az", help="parameter set: az or el (default az)")
    parser.add_argument("--stop-time", type=float, default=10.0, help="[s] (default 10)")
    parser.add_argument("--input", action="append", default=[], metavar="COMPONENT.VAR=VALUE",
                        help="held input value set before initialization (repeatable)")
    parser.add_argument("--record", action="append", metavar="COMPONENT.VAR",
                        help="Real variable to record (repeatable; default: Fig. 9 signals and a few more)")
    parser.add_argument("--csv", required=True, help="result file: time,<component>.<variable>,...")
    args = parser.parse_args(argv)
    try:
        inputs = {}
        for item in args.input:
            name, sep, value = item.partition("=")
            if not sep:
                raise EngineError(f"--input '{item}' is not COMPONENT.VAR=VALUE")
            inputs[name] = float(value)
        with tempfile.TemporaryDirectory(prefix="servo_ssp_") as tmp:
            pkg = Path(args.package)
            root = pkg if pkg.is_dir() else extract(pkg, tmp)
            ssd_dir = variant_dir(root, args.set)
            n = round(args.stop_time / base_step(ssd_dir))
            start = time.perf_counter()
            record = tuple(args.record or DEFAULT_RECORD)
            if args.engine == "libcosim":
                times, series = run_libcosim(ssd_dir, n, inputs, record)
            else:
                times, series = run_ecos(ssd_dir, n, inputs, record, set_name=args.set)
            wall = time.perf_counter() - start
        write_csv(args.csv, times, series)
    except (EngineError, OSError, ValueError, zipfile.BadZipFile) as exc:
        print(f"servo_package.engines: error: {exc}", file=sys.stderr)
        return 1
    print(f"{args.engine}: {n} steps to t={times[-1]:.6g} s in {wall:.2f} s -> {args.csv}")
    for name, (comp, var, unit) in SYSTEM_OUTPUTS.items():     # the Fig. 9 signals at the end
        column = series.get(f"{comp}.{var}")
        if column:
            print(f"  {name:<14} {column[-1]:<12.6g} {unit:<6} (peak-to-peak "
                  f"{max(column) - min(column):.6g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
