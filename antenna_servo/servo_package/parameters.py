"""The parameter sets (topology.PARAMETER_SETS): every parameter of every block.

Values come from three places, so none is copied by hand:
* the axis-specific values (Hill 1988, Table 1) from the physics modules'
  AZIMUTH / ELEVATION dicts, imported from fmus/ (single source of truth), or
  the named table a set puts in their place (e.g. the amplifier's
  APPENDIX_AZIMUTH for `az_appendix`);
* the controller's designed gains (the PID equivalent, and the estimator/state-
  feedback law as A, B, C, D with its rate-limit feedback G, F) from the controller
  block's build input fmus/controller/controller_gains.json, written on purpose by
  `python -m antenna_servo.validation.controller_design --write`;
  the sets keep mode 0 (PID, the paper's limit-cycle run), mode 1 selects the other;
* every other parameter from the FMU itself, read back from an instantiated
  FMU (the value it runs with when nothing is set; the XML start attribute is
  rounded to 16 digits by pythonfmu and would differ by an ulp).
"""
import importlib.util
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from ..fmi.slaves import open_slave
from ..fmus.blocks import BLOCKS, CONTROLLER_GAINS as GAINS_PATH
from .topology import PARAMETER_SETS

REPO = Path(__file__).resolve().parents[1]
FMU_SOURCES = REPO / "fmus"

# component -> physics module (relative to fmus/) holding AZIMUTH and ELEVATION
PHYSICS = {name: b.physics for name, b in BLOCKS.items() if b.tables}
AXES = {"az": "AZIMUTH", "el": "ELEVATION"}
CONTROLLER_GAINS = FMU_SOURCES / GAINS_PATH


@dataclass(frozen=True)
class Parameter:
    name: str            # "<component>.<variable>"
    type: str            # Real | Integer | Boolean
    value: object
    unit: str | None
    #: "[derived: how]" for a value neither read from the paper nor assumed (physics DERIVED)
    derivation: str | None = None
    #: the type as the FMU declares it (FMI 3.0: Float64, Int32; what SSP 2.0 writes)
    fmi_type: str | None = None


def load_physics(component):
    """Import a physics module under a private name: the FMUs import the same
    module names into this interpreter, and the first module of a name wins."""
    path = FMU_SOURCES / PHYSICS[component]
    common = str(FMU_SOURCES / "common")       # for `from lti import ...`
    if common not in sys.path:
        sys.path.append(common)
    spec = importlib.util.spec_from_file_location(f"_ssp_physics_{component}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def controller_values(path=CONTROLLER_GAINS):
    """{controller parameter: value} from the design file (both axes use one design)."""
    gains = json.loads(Path(path).read_text())
    out = {"sample_period": gains["sample_period"],
           **{k: gains["pid"][k] for k in ("kp", "ki", "kd")}}
    for name in ("A", "B", "C", "D", "G", "F"):
        for i, row in enumerate(gains["state_space"][name], start=1):
            for j, v in enumerate(row, start=1):
                out[f"{name}[{i},{j}]"] = float(v)
    return out


def table_name(component, set_name):
    """Name of the physics module's dict that set `set_name` takes for `component`."""
    axis, tables, _ = PARAMETER_SETS[set_name]
    return tables.get(component, AXES[axis])


def axis_values(component, set_name):
    """{variable name: value} of one block's dict in a set, arrays flattened to name[i]."""
    if component == "controller":
        return controller_values()
    if component not in PHYSICS:
        return {}
    table = getattr(load_physics(component), table_name(component, set_name))
    flat = {}
    for name, value in table.items():
        if isinstance(value, (list, tuple)):
            for i, v in enumerate(value, start=1):
                flat[f"{name}[{i}]"] = float(v)
        else:
            flat[name] = value
    return flat


def fmu_defaults(fmu_path, instance="ssp_build"):
    """{parameter name: (type, value)} as the instantiated FMU reports them."""
    with open_slave(fmu_path, instance, logging_on=False) as fmu:
        fmu.enter_initialization(0.0)
        return {v.name: (v.type, fmu.get_value(v.name))
                for v in fmu.info.variables.values() if v.causality == "parameter"}


def derivations(component, set_name):
    """{variable: "[derived: how]"} of one block's table in a set (physics module's DERIVED)."""
    if component not in PHYSICS:
        return {}
    derived = getattr(load_physics(component), "DERIVED", {})
    return derived.get(table_name(component, set_name), {})


def parameter_set(set_name, infos, defaults):
    """The complete set `set_name`: [Parameter] in component and FMU order.

    infos: {component: fmi FmuInfo}; defaults: {component: fmu_defaults(...)}.
    """
    params = []
    for component, info in infos.items():
        overrides = axis_values(component, set_name)
        derived = derivations(component, set_name)
        declared = {v.name: v for v in info.variables.values() if v.causality == "parameter"}
        unknown = sorted(set(overrides) - set(declared))
        if unknown:
            raise ValueError(f"{PHYSICS.get(component, CONTROLLER_GAINS.name)}: {table_name(component, set_name)} has {unknown}, "
                             f"which {info.path.name} does not declare as parameters")
        for name, var in declared.items():
            type_, value = defaults[component][name]
            value = overrides.get(name, value)
            value = {"Real": float, "Integer": int, "Boolean": bool}[type_](value)
            params.append(Parameter(f"{component}.{name}", type_, value, var.unit,
                                    derived.get(name), var.fmi_type))
    return params
