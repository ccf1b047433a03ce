"""What a built FMU declares: variables, unit definitions, step constraint.

Read straight from modelDescription.xml so the SSD mirrors the FMU exactly
(unit names and BaseUnit attributes are copied, not re-derived).
"""
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

from .topology import STEP_ANNOTATION

# FMI causality -> SSD connector kind (other causalities get no connector)
KINDS = {"input": "input", "output": "output", "parameter": "parameter"}
TYPES = ("Real", "Integer", "Boolean", "String")


class FmuError(ValueError):
    """A built FMU the package cannot be made from (one-line reason)."""


@dataclass
class Variable:
    name: str
    causality: str
    type: str
    unit: str | None


@dataclass
class StepConstraint:
    kind: str                    # sampled | continuous | memoryless
    attributes: dict             # as written in the FMU's annotation

    @property
    def step(self):
        """The step this block asks for [s]: sample period or largest accurate step."""
        value = self.attributes.get("samplePeriod", self.attributes.get("maxStepSize"))
        return None if value is None else float(value)


@dataclass
class FmuInfo:
    path: Path
    model_name: str
    variables: list = field(default_factory=list)
    units: dict = field(default_factory=dict)     # name -> BaseUnit attributes
    step: StepConstraint | None = None

    def variable(self, name):
        for v in self.variables:
            if v.name == name:
                return v
        raise FmuError(f"{self.path}: no variable '{name}'")


def read(path):
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError) as exc:
        raise FmuError(f"{path}: cannot read modelDescription.xml ({exc})") from None
    info = FmuInfo(path, root.get("modelName"))
    for unit in root.iterfind("UnitDefinitions/Unit"):
        base = unit.find("BaseUnit")
        info.units[unit.get("name")] = dict(base.attrib) if base is not None else {}
    for sv in root.iterfind("ModelVariables/ScalarVariable"):
        if sv.get("causality") not in KINDS:
            continue
        typed = next((t for t in sv if t.tag in TYPES), None)
        if typed is None:
            raise FmuError(f"{path}: variable '{sv.get('name')}' has no supported type")
        info.variables.append(Variable(sv.get("name"), sv.get("causality"), typed.tag,
                                       typed.get("unit")))
    for tool in root.iterfind("VendorAnnotations/Tool"):
        if tool.get("name") == STEP_ANNOTATION:
            c = tool.find("StepConstraint")
            if c is None or c.get("kind") is None:
                raise FmuError(f"{path}: {STEP_ANNOTATION} annotation has no StepConstraint kind")
            info.step = StepConstraint(c.get("kind"), dict(c.attrib))
    if info.step is None:
        raise FmuError(f"{path}: no {STEP_ANNOTATION} vendor annotation")
    for v in info.variables:
        if v.unit is not None and v.unit not in info.units:
            raise FmuError(f"{path}: variable '{v.name}' has unit '{v.unit}' "
                           "missing from UnitDefinitions")
    return info
