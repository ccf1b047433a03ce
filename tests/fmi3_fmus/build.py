"""Build the FMI 3.0 test FMUs (models.c) with gcc against fmpy's FMI 3.0 headers: one shared
library per model, its modelDescription.xml written here, zipped into `<model>.fmu`.

Every FMI 3.0 function a model does not implement is generated as a stub returning
fmi3Error, from the function types in fmi3FunctionTypes.h (fmpy loads every function of the
standard by name).  Value references are unique across types, as FMI 3.0 requires: Float64
from 0, Float32 from 100, Int32 from 200, Boolean from 300 (models.c uses the same bases).
"""
import re
from pathlib import Path
from xml.sax.saxutils import quoteattr

from foreign_fmus.build import compile_fmu

HERE = Path(__file__).resolve().parent
BASE = {"Float64": 0, "Float32": 100, "Int32": 200, "Boolean": 300}
TIME_VR = 999
# models.c's slots per type (its enums), by name
SLOTS = {"Float64": ["y", "offset", "amplitude", "omega", "u", "T", "y0", "x", "stop_time",
                     "max_step"],
         "Float32": ["y32", "u32", "k"], "Int32": ["count"], "Boolean": ["positive", "discard_on_end"]}
# the units the models use, with their SI base units (as the project's blocks define them)
UNITS = {"V": {"kg": "1", "m": "2", "s": "-3", "A": "-1"}, "s": {"s": "1"},
         "rad/s": {"s": "-1", "rad": "1"}, "m": {"m": "1"}, "m/s": {"m": "1", "s": "-1"},
         "deg/s": {"s": "-1", "rad": "1", "factor": "0.017453292519943295"}}

# name, slot (None: the name), type, causality, variability, start, unit
_COUNT = ("count", None, "Int32", "output", "discrete", None, None)
MODELS = {
    "source": [("y", None, "Float64", "output", "continuous", None, "V"),
               ("offset", None, "Float64", "parameter", "fixed", 0.0, "V"),
               ("amplitude", None, "Float64", "parameter", "fixed", 1.0, "V"),
               ("omega", None, "Float64", "parameter", "fixed", 1.0, "rad/s"),
               ("y32", None, "Float32", "output", "continuous", None, "V"),
               _COUNT, ("positive", None, "Boolean", "output", "discrete", None, None)],
    "lag": [("u", None, "Float64", "input", "continuous", 0.0, "V"),
            ("y", None, "Float64", "output", "continuous", None, "V"),
            ("T", None, "Float64", "parameter", "fixed", 1.0, "s"),
            ("y0", None, "Float64", "parameter", "fixed", 0.0, "V"), _COUNT],
    "gain32": [("u32", None, "Float32", "input", "continuous", 0.0, "V"),
               ("y32", None, "Float32", "output", "continuous", None, "V"),
               ("k", None, "Float32", "parameter", "fixed", 1.0, None), _COUNT],
    "terminator": [("u", None, "Float64", "input", "continuous", 0.0, "m/s"),
                   ("x", None, "Float64", "output", "continuous", None, "m"),
                   ("stop_time", None, "Float64", "parameter", "fixed", 1.0, "s"),
                   ("discard_on_end", None, "Boolean", "parameter", "fixed", False, None),
                   _COUNT],
    "discarder": [("u", None, "Float64", "input", "continuous", 0.0, "V"),
                  ("y", None, "Float64", "output", "continuous", None, "V"),
                  ("T", None, "Float64", "parameter", "fixed", 1.0, "s"),
                  ("y0", None, "Float64", "parameter", "fixed", 0.0, "V"),
                  ("max_step", None, "Float64", "parameter", "fixed", 0.1, "s"), _COUNT],
}
# the source again, its outputs in deg/s: a rate command for the servo's DAC
MODELS["rate_source"] = [(n, sl, t, c, v, st, "deg/s" if u == "V" else u)
                         for n, sl, t, c, v, st, u in MODELS["source"]]
#: the C model each FMU compiles (by default its own name)
SOURCE_MODEL = {"rate_source": "source"}
#: outputs that feed through from the model's inputs (the others depend on none)
FEEDTHROUGH = {"gain32": {"y32": ["u32"]}}
#: models whose doStep takes only a fixed step (the others can vary it)
FIXED_STEP = {"discarder"}


def vr(typ, slot):
    return BASE[typ] + SLOTS[typ].index(slot)


def model_description(model):
    # FMI 3.0 wants exactly one independent variable (not read or written by the models)
    rows, structure, initial, used = [f'    <Float64 name="time" valueReference="{TIME_VR}" '
                                      'causality="independent" variability="continuous" '
                                      'unit="s"/>'], [], [], {"s"}
    refs = {name: vr(typ, slot or name) for name, slot, typ, *_ in MODELS[model]}
    for name, slot, typ, causality, variability, start, unit in MODELS[model]:
        attrs = f' unit="{unit}"' if unit else ""
        used |= {unit} if unit else set()
        if start is not None:
            text = ("true" if start else "false") if typ == "Boolean" else repr(start)
            attrs += f" start={quoteattr(text)}"
        rows.append(f'    <{typ} name={quoteattr(name)} valueReference="{refs[name]}" '
                    f'causality="{causality}" variability="{variability}"{attrs}/>')
        if causality == "output":
            deps = " ".join(str(refs[d]) for d in FEEDTHROUGH.get(model, {}).get(name, []))
            structure.append(f'    <Output valueReference="{refs[name]}" dependencies="{deps}"/>')
            initial.append(f'    <InitialUnknown valueReference="{refs[name]}" dependencies="{deps}"/>')
    units = "".join(f'    <Unit name="{u}"><BaseUnit ' + " ".join(f'{k}="{v}"' for k, v in
                                                               UNITS[u].items()) + '/></Unit>\n'
                    for u in sorted(used))
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiModelDescription fmiVersion="3.0" modelName="{model}" '
            f'instantiationToken="{{fmi3-{model}}}" generationTool="antenna-servo FMI 3.0 test FMUs" '
            'variableNamingConvention="flat">\n'
            f'  <CoSimulation modelIdentifier="{model}" canGetAndSetFMUState="true" '
            f'canHandleVariableCommunicationStepSize="{"false" if model in FIXED_STEP else "true"}"/>\n'
            f'  <UnitDefinitions>\n{units}  </UnitDefinitions>\n'
            '  <ModelVariables>\n' + "\n".join(rows) + '\n  </ModelVariables>\n'
            '  <ModelStructure>\n' + "\n".join(structure + initial) + '\n  </ModelStructure>\n'
            '</fmiModelDescription>\n')


_TYPEDEF = re.compile(r"typedef\s+(const char\*|fmi3Status|fmi3Instance|void)\s+(fmi3\w+)TYPE\s*"
                      r"\(([^;]*?)\);", re.S)


def stubs(headers, implemented):
    """C definitions returning an error for every FMI 3.0 function not in `implemented`."""
    out = ['#include "fmi3Functions.h"']
    text = (Path(headers) / "fmi3FunctionTypes.h").read_text()
    for ret, name, args in _TYPEDEF.findall(text):
        if name in implemented:
            continue
        args = " ".join(args.split())
        params = [] if args in ("", "void") else [a.strip() for a in args.split(",")]
        names = [re.findall(r"(\w+)\s*(?:\[\])?$", p)[0] for p in params]
        body = " ".join(f"(void){n};" for n in names)
        value = {"fmi3Status": "return fmi3Error;", "fmi3Instance": "return NULL;",
                 "const char*": 'return "3.0";', "void": ""}[ret]
        out.append(f"{ret} {name}({args or 'void'}) {{ {body} {value} }}")
    return "\n".join(out) + "\n"


def build(model, out_dir, headers):
    """Compile `model` and package it as out_dir/<model>.fmu; returns the path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    source = (HERE / "models.c").read_text()
    implemented = set(re.findall(r"^[\w ]+\*?\s*(fmi3\w+)\(", source, re.M))
    implemented |= {f"fmi3{op}{t}" for op in ("Get", "Set") for t in BASE}     # ACCESS(...)
    stub_c = out_dir / f"{model}_stubs.c"
    stub_c.write_text(stubs(headers, implemented))
    return compile_fmu(out_dir, model, [HERE / "models.c", stub_c],
                       [f"-DMODEL_{SOURCE_MODEL.get(model, model).upper()}",
                        f'-DMODEL_TOKEN="fmi3-{model}"', f"-I{headers}"],
                       model_description(model), "x86_64-linux")


def build_all(out_dir):
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    return {m: build(m, out_dir, headers) for m in MODELS}

