"""Build the foreign C FMUs (foreign.c) with gcc: one shared library per model, its
modelDescription.xml written here, zipped into `<model>.fmu`.

Like many third-party exports they declare no units, no output dependencies (FMI 2.0 then
means "depends on every input") and no DefaultExperiment step size.  `selector` is the gain's
code with its Integer `mode` declared as an Enumeration parameter of items named like the
FMI reference FMUs' ("Option 1", "Option 2"), which an SSV binds by item name.
"""
import subprocess
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

HERE = Path(__file__).resolve().parent

# name, type, causality, variability, value reference, start (None: none)
_INTEGRATOR = [("u", "Real", "input", "continuous", 0, 0.0),
               ("x", "Real", "output", "continuous", 1, None),
               ("k", "Real", "parameter", "fixed", 2, 1.0),
               ("x0", "Real", "parameter", "fixed", 3, 0.0),
               ("steps", "Integer", "output", "discrete", 0, None),
               ("positive", "Boolean", "output", "discrete", 0, None)]
MODELS = {
    "integrator": _INTEGRATOR,
    "terminator": _INTEGRATOR + [("stop_time", "Real", "parameter", "fixed", 7, 9.0)],
    "mass": [("F", "Real", "input", "continuous", 8, 0.0),
             ("v", "Real", "output", "continuous", 9, None),
             ("m", "Real", "parameter", "fixed", 10, 1.0),
             ("v0", "Real", "parameter", "fixed", 11, 1.0)],
    "spring": [("v", "Real", "input", "continuous", 12, 0.0),
               ("F", "Real", "output", "continuous", 13, None),
               ("k", "Real", "parameter", "fixed", 14, 1.0)],
    "gain": [("u", "Real", "input", "continuous", 0, 0.0),
             ("a", "Real", "parameter", "fixed", 4, 1.0),
             ("b", "Real", "parameter", "fixed", 5, 0.0),
             ("y", "Real", "output", "continuous", 6, None),
             ("mode", "Integer", "input", "discrete", 1, 0),
             ("enable", "Boolean", "input", "discrete", 1, True)],
    "selector": [("u", "Real", "input", "continuous", 0, 0.0),
                 ("a", "Real", "parameter", "fixed", 4, 1.0),
                 ("b", "Real", "parameter", "fixed", 5, 0.0),
                 ("y", "Real", "output", "continuous", 6, None),
                 ("mode", "Enumeration", "parameter", "fixed", 1, 0),
                 ("enable", "Boolean", "input", "discrete", 1, True)],
}
# the C model each FMU compiles (by default its own name)
SOURCE_MODEL = {"selector": "gain"}
# model -> (declared type of its Enumeration variables, [(item, value, description)])
ENUMERATIONS = {"selector": ("Sign", [("Option 1", 0, "y = a*u + b"),
                                      ("Option 2", 1, "y = -(a*u + b)")])}


def model_description(model):
    rows, outputs = [], []
    enum_type, items = ENUMERATIONS.get(model, (None, []))
    for i, (name, typ, causality, variability, vr, start) in enumerate(MODELS[model], 1):
        attrs = f' declaredType="{enum_type}"' if typ == "Enumeration" else ""
        if start is not None:
            text = ("true" if start else "false") if typ == "Boolean" else repr(start)
            attrs += f" start={quoteattr(text)}"
        rows.append(f'    <ScalarVariable name={quoteattr(name)} valueReference="{vr}" '
                    f'causality="{causality}" variability="{variability}">'
                    f'<{typ}{attrs}/></ScalarVariable>')
        if causality == "output":
            outputs.append(f'      <Unknown index="{i}"/>')
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiModelDescription fmiVersion="2.0" modelName="{model}" '
            f'guid="{{foreign-{model}}}" generationTool="foreign test FMUs" '
            'variableNamingConvention="flat" numberOfEventIndicators="0">\n'
            f'  <CoSimulation modelIdentifier="{model}" canHandleVariableCommunicationStepSize="true" '
            'canGetAndSetFMUstate="true"/>\n'
            + _type_definitions(enum_type, items) +
            '  <ModelVariables>\n' + "\n".join(rows) + '\n  </ModelVariables>\n'
            '  <ModelStructure>\n    <Outputs>\n' + "\n".join(outputs) +
            '\n    </Outputs>\n    <InitialUnknowns>\n' + "\n".join(outputs) +
            '\n    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n')


def _type_definitions(enum_type, items):
    if enum_type is None:
        return ""
    rows = "".join(f'        <Item name={quoteattr(n)} value="{v}" description={quoteattr(d)}/>\n'
                   for n, v, d in items)
    return (f'  <TypeDefinitions>\n    <SimpleType name="{enum_type}">\n      <Enumeration>\n'
            f'{rows}      </Enumeration>\n    </SimpleType>\n  </TypeDefinitions>\n')


def build(model, out_dir, headers):
    """Compile `model` and package it as out_dir/<model>.fmu; returns the path."""
    return compile_fmu(out_dir, model, [HERE / "foreign.c"],
                       [f"-DMODEL_{SOURCE_MODEL.get(model, model).upper()}", f"-I{headers}"],
                       model_description(model), "linux64")


def compile_fmu(out_dir, model, sources, flags, md_text, platform):
    """gcc `sources` into `<model>.so` and zip it with its modelDescription as
    out_dir/<model>.fmu (binaries/<platform>/); returns the path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    lib = out_dir / f"{model}.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", *flags,
                    *map(str, sources), "-o", str(lib), "-lm"], check=True, capture_output=True,
                   text=True)
    fmu = out_dir / f"{model}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md_text)
        z.write(lib, f"binaries/{platform}/{model}.so")
    return fmu


def build_all(out_dir):
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    return {m: build(m, out_dir, headers) for m in MODELS}
