"""Make a hardware-tuned variant of a block without editing fmus/build.py, and check it
against the block it replaces.

    python -m antenna_servo.fmus.variant table --csv measured_flow.csv --name valve_lab7 \\
        --out build/fmus/variants/valve_lab7.fmu
        a valve whose flow curve is a measured table (FLOW_TABLE below; an example ships as
        fmus/variants/lab_flow.csv), on the structure of the shipped measured valve
        (second-order roll-off, hysteresis, deadband, piecewise-linear flow);
    python -m antenna_servo.fmus.variant class my_valve.py [--module my_valve_physics.py ...] --like valve \\
        --out build/fmus/variants/my_valve.fmu
        a block written as a Python class (a ServoSlave, see fmus/common/servo_block.py and
        fmus/variants/valve_measured.py) with modules of its own names.

Either way the FMU is built like the shipped blocks and its interface is checked against the
original's FMU (build/fmus/<like>.fmu): every input and output of the original must exist in
the variant (after `--port-map`, a JSON/TOML table of original name = variant name) with the
same causality and type, and a unit that is the same or convertible (then the orchestrator
converts it on the connections).  Parameters may differ.  A mismatch exits 7 naming each
difference; then run the variant with `--swap valve=FILE` (and `--port-map valve=FILE`).
"""
import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent
EXAMPLE_TABLE = ROOT / "variants" / "lab_flow.csv"
FLOW_TABLE = ("a CSV with columns 'current [mA]' and 'flow [in3/s]' (also in³/s; any order, other "
              "columns ignored, '#' lines are comments), rows in strictly increasing current, at "
              "least two")
EXIT_MISMATCH = 7
EXIT_BAD_INPUT = 2


class VariantError(Exception):
    def __init__(self, message, code=EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


def read_table(path):
    """(currents mA, flows in3/s) of a measured flow table CSV, strictly increasing current."""
    from antenna_servo.fmi.errors import HostError
    from antenna_servo.fmi.tables import read_csv_columns
    path = Path(path)
    try:
        names, units, data = _read(path, read_csv_columns)
    except HostError as exc:
        raise VariantError(str(exc)) from None
    cols = dict(zip(names, units))
    if "current" not in cols or "flow" not in cols:
        raise VariantError(f"{path}: needs columns 'current [mA]' and 'flow [in3/s]' "
                           f"(has {', '.join(names)}; example: {EXAMPLE_TABLE.name})")
    for name, unit in (("current", "mA"), ("flow", "in3/s")):
        if cols[name] not in (None, unit):
            raise VariantError(f"{path}: column '{name}' must be in {unit}, not {cols[name]}")
    c, f = data[:, names.index("current")], data[:, names.index("flow")]
    if len(c) < 2 or any(b <= a for a, b in zip(c, c[1:])):
        raise VariantError(f"{path}: 'current' must have at least two strictly increasing values")
    return [float(x) for x in c], [float(x) for x in f]


def _read(path, reader):
    # the stimulus reader wants 'time' first: present the table's first column under that name
    text = path.read_text(encoding="utf-8") if path.is_file() else None
    if text is None:
        raise VariantError(f"{path}: file not found")
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    if not lines:
        raise VariantError(f"{path}: empty")
    header = lines[0].split(",")
    with tempfile.TemporaryDirectory(prefix="variant_") as tmp:
        p = Path(tmp) / "table.csv"
        p.write_text(",".join(["time"] + header) + "\n" + "\n".join(
            f"{i},{line}" for i, line in enumerate(lines[1:])) + "\n", encoding="utf-8")
        names, units, data = reader(p)
    return names[1:], units[1:], data[:, 1:]


def table_sources(name, currents, flows, stage):
    """Script and physics module of a measured-table valve called `name`, in `stage`."""
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) or name in ("valve", "valve_measured"):
        raise VariantError(f"--name {name!r}: a Python identifier other than the shipped blocks'")
    script = (ROOT / "variants" / "valve_measured.py").read_text()
    physics = (ROOT / "variants" / "valve_measured_flow.py").read_text()
    script = script.replace("from valve_measured_flow import", f"from {name}_flow import")
    script = script.replace('self.modelName = "valve_measured"', f'self.modelName = "{name}"')
    script = script.replace("class MeasuredValveFMU", f"class {name.title().replace('_', '')}FMU")
    physics = re.sub(r"^CURRENTS = \[.*?\]$", f"CURRENTS = {currents!r}", physics, flags=re.M)
    physics = physics.replace('"table_flow": default_flows()', f'"table_flow": {flows!r}')
    stage.mkdir(parents=True, exist_ok=True)
    (stage / f"{name}.py").write_text(script)
    (stage / f"{name}_flow.py").write_text(physics)
    return stage / f"{name}.py", [stage / f"{name}_flow.py"]


def build(script, modules, out, prefix):
    """Build in a separate process: pythonfmu's builder imports the script by module name."""
    code = ("import sys, json; from antenna_servo.fmus.build import build_fmu; a = json.loads(sys.argv[1]); "
            "build_fmu(a['script'], a['modules'], a['out'], a['prefix'])")
    # the builder runs in the package's folder: the paths it gets must not be relative
    args = json.dumps({"script": str(Path(script).resolve()),
                       "modules": [str(Path(m).resolve()) for m in modules],
                       "out": str(Path(out).resolve()), "prefix": prefix})
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    p = subprocess.run([sys.executable, "-c", code, args], cwd=ROOT.parents[1], capture_output=True,
                       text=True)
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["unknown error"])[-1]
        raise VariantError(f"{script}: the FMU could not be built: {last}")
    return Path(out)


def interface_problems(original, variant, port_map=None):
    """What keeps `variant` (an FMU path) from replacing `original`; [] if nothing, plus the
    notes on converted units."""
    from antenna_servo.fmi.model_description import read_fmu
    a, b = read_fmu(original), read_fmu(variant)
    port_map = port_map or {}
    problems, notes = [], []
    for v in a.variables.values():
        if v.causality not in ("input", "output"):
            continue
        name = port_map.get(v.name, v.name)
        w = b.variables.get(name)
        if w is None:
            problems.append(f"{v.causality} '{v.name}'" + (f" (as '{name}')" if name != v.name else "")
                            + " is missing")
            continue
        if w.causality != v.causality:
            problems.append(f"'{name}' is an {w.causality}, the original's '{v.name}' an {v.causality}")
        if w.type != v.type:
            problems.append(f"'{name}' is {w.type}, the original's {v.type}")
        if (v.unit or None) != (w.unit or None):
            ua, ub = a.units.get(v.unit) if v.unit else None, b.units.get(w.unit) if w.unit else None
            if ua is not None and ub is not None and ua.compatible(ub):
                notes.append(f"'{name}' is in {w.unit}, the original's in {v.unit}: converted when swapped")
            else:
                problems.append(f"'{name}' is in {w.unit or 'no unit'}, the original's in "
                                f"{v.unit or 'no unit'}, which cannot be converted")
    return problems, notes


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_servo.fmus.variant", description=__doc__.splitlines()[0],
                                epilog="exit codes: 0 built and checked, 2 bad input, "
                                       "7 the interface does not match the original's")
    sub = p.add_subparsers(dest="kind", required=True)
    t = sub.add_parser("table", help="a valve with a measured flow table")
    t.add_argument("--csv", required=True, help=f"the measured table: {FLOW_TABLE} "
                                                 f"(example: {EXAMPLE_TABLE})")
    t.add_argument("--name", required=True, help="the variant's module name (e.g. valve_lab7)")
    c = sub.add_parser("class", help="a block written as a Python class")
    c.add_argument("script", help="the FMU script (its class derives from ServoSlave)")
    c.add_argument("--module", action="append", default=[], help="a module it imports (repeatable)")
    c.add_argument("--like", required=True, help="the block it replaces (valve, motor, ...)")
    for q in (t, c):
        q.add_argument("--out", required=True, help="the FMU to write")
        q.add_argument("--original", help="the original's FMU (default build/fmus/<block>.fmu "
                                          "in the current folder)")
        q.add_argument("--port-map", help="JSON/TOML table: original port = variant port")
    args = p.parse_args(argv)
    try:
        like = "valve" if args.kind == "table" else args.like
        # like every command, relative to the current folder (build/ is where make puts the FMUs)
        original = Path(args.original or Path("build") / "fmus" / f"{like}.fmu")
        if not original.is_file():
            raise VariantError(f"{original}: the original's FMU is not built (make fmus)")
        port_map = {}
        if args.port_map:
            from antenna_servo.fmi.tables import read_port_map
            port_map = read_port_map(args.port_map)
        with tempfile.TemporaryDirectory(prefix="variant_") as tmp:
            if args.kind == "table":
                currents, flows = read_table(args.csv)
                script, modules = table_sources(args.name, currents, flows, Path(tmp))
                prefix = args.name
            else:
                script, modules = Path(args.script), [Path(m) for m in args.module]
                for f in [script, *modules]:
                    if not f.is_file():
                        raise VariantError(f"{f}: file not found")
                prefix = script.stem
            out = build(script, modules, args.out, prefix)
        problems, notes = interface_problems(original, out, port_map)
        if problems:
            raise VariantError(f"{out}: does not fit {like}'s interface: " + "; ".join(problems),
                               EXIT_MISMATCH)
        print(f"built {out}: fits {like}'s interface" + ("; " + "; ".join(notes) if notes else ""))
        return 0
    except VariantError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.code
    except Exception as exc:      # orchestrator errors reading the FMUs, and bugs: one line
        code = getattr(exc, "exit_code", 1)
        print(f"error: {exc}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
