"""The FMI 2.0 edition of the servo blocks: ServoBlock (servo_block.py) as a pythonfmu Fmi2Slave.

Every declaration is also registered as a pythonfmu variable under the same value reference,
so pythonfmu's builder, its stock binary and our native layer see the same FMU; to_xml adds
what pythonfmu's modelDescription leaves out and third-party tools rely on: units and their
UnitDefinitions, output dependencies, the step constraint as a vendor annotation (and
DefaultExperiment), the reproducible GUID and the FMU state capabilities.

The build vendors this file into every FMU under a block-specific module name.
"""
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer, Boolean
from pythonfmu.enums import Fmi2Status

from servo_block import STEP_ANNOTATION_TOOL, ServoBlock

_PYTHONFMU = {"real": Real, "integer": Integer, "boolean": Boolean}


class ServoSlave(ServoBlock, Fmi2Slave):
    """A servo block as an FMI 2.0 co-simulation slave (see module docstring)."""

    def __init__(self, **kwargs):
        Fmi2Slave.__init__(self, **kwargs)
        ServoBlock.__init__(self, **kwargs)

    def _declare(self, var):
        ServoBlock._declare(self, var)
        kwargs = dict(causality=Fmi2Causality[var.causality], description=var.description,
                      getter=var.getter, setter=var.setter)
        if var.causality == "parameter" or var.kind == "boolean":   # as pythonfmu writes them
            kwargs["variability"] = Fmi2Variability[var.variability]
        if var.causality == "input":
            kwargs["start"] = var.start
        self.register_variable(_PYTHONFMU[var.kind](var.name, **kwargs), nested=False)

    def log(self, msg, status=Fmi2Status.ok, category=None):
        ServoBlock.log(self, msg, status, category)

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        root.set("guid", self.identity("2.0"))
        root.attrib.pop("generationDateAndTime", None)

        cosim = root.find("CoSimulation")
        cosim.set("needsExecutionTool", "false")
        cosim.set("canGetAndSetFMUstate", "true")
        cosim.set("canSerializeFMUstate", "true")
        cosim.set("canHandleVariableCommunicationStepSize", "true")

        children = list(root)
        for child in children:
            root.remove(child)
        unit_defs = Element("UnitDefinitions")
        for name, attrs in self.unit_definitions():
            SubElement(SubElement(unit_defs, "Unit", name=name), "BaseUnit", attrs)

        vendor = Element("VendorAnnotations")
        tool = SubElement(vendor, "Tool", name=STEP_ANNOTATION_TOOL)
        SubElement(tool, "StepConstraint", self.step_constraint_attributes())

        experiment = Element("DefaultExperiment", startTime="0.0", stopTime="40.0")
        value = self.step_constraint()[1]
        if value is not None:
            experiment.set("stepSize", repr(value))

        for child in children:
            if child.tag == "CoSimulation":
                root.append(child)
                root.append(unit_defs)
            elif child.tag == "LogCategories":
                root.append(child)
                root.append(experiment)
                root.append(vendor)
            elif child.tag == "ModelVariables":
                self._add_units(child)
                root.append(child)
            elif child.tag == "ModelStructure":
                root.append(self._model_structure())
        return root

    def _add_units(self, variables):
        for sv in variables:
            name = sv.get("name")
            real = sv.find("Real")
            if real is not None:
                real.set("unit", self._units[name])

    def _model_structure(self):
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        structure = Element("ModelStructure")
        for tag in ("Outputs", "InitialUnknowns"):
            node = SubElement(structure, tag)
            for name, _ in self._outputs:
                deps = self._dependencies[name]
                attrs = {"index": str(index[name]),
                         "dependencies": " ".join(str(index[d]) for d in deps)}
                if deps:
                    attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
                SubElement(node, "Unknown", attrs)
        return structure
