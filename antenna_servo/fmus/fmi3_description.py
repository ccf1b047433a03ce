"""The FMI 3.0 modelDescription of a servo block, written from its one declaration.

The same records (ServoBlock.variables: kind, causality, variability, start, unit,
dependencies) that the FMI 2.0 edition hands to pythonfmu give here Float64, Int32 and
Boolean variables with their units, the UnitDefinitions, ModelStructure with the outputs'
dependencies (by value reference, as FMI 3.0 counts them), the step constraint as an
Annotation (the same element as the FMI 2.0 VendorAnnotations tool) and DefaultExperiment.

A Float64 variable's unit is its declaredType: one Float64Type per unit, named after it, as
the Modelica Reference FMUs declare theirs (fmi-sim 0.7.0 reads a unit only there: its
parser refuses a `unit` attribute on a variable).

FMI 3.0 requires an independent variable: `time` [s] gets the value reference after the
block's last one (the native layer answers it with the instance's time), so every block
variable keeps the value reference it has in the FMI 2.0 edition.
"""
from xml.etree.ElementTree import Element, SubElement, indent, tostring

TYPES = {"real": "Float64", "integer": "Int32", "boolean": "Boolean"}
GENERATION_TOOL = "antenna-servo fmus.fmi3_description"


def _number(kind, value):
    if kind == "boolean":
        return "true" if value else "false"
    if kind == "integer":
        return str(int(value))
    return repr(float(value))


def time_reference(block):
    """The value reference of the independent variable `time`."""
    return len(block.variables)


def model_description(block, model_identifier):
    """The modelDescription.xml bytes of an instantiated block (a ServoBlock)."""
    root = Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": block.modelName,
        "instantiationToken": block.identity("3.0"),
        "description": block.description or block.modelName,
        "author": block.author, "version": block.version,
        "generationTool": GENERATION_TOOL, "variableNamingConvention": "structured"})
    SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier, "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "canHandleVariableCommunicationStepSize": "true",
        "hasEventMode": "false", "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false", "canReturnEarlyAfterIntermediateUpdate": "false"})
    units = SubElement(root, "UnitDefinitions")
    types = Element("TypeDefinitions")
    for name, attrs in block.unit_definitions(extra=("s",)):
        SubElement(SubElement(units, "Unit", name=name), "BaseUnit", attrs)
        SubElement(types, "Float64Type", name=name, unit=name)
    root.append(types)
    categories = SubElement(root, "LogCategories")
    for name, text in block.log_categories.items():
        SubElement(categories, "Category", name=name, description=text)
    experiment = SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="40.0")
    step = block.step_constraint()[1]
    if step is not None:
        experiment.set("stepSize", repr(step))

    variables = SubElement(root, "ModelVariables")
    SubElement(variables, "Float64", name="time", valueReference=str(time_reference(block)),
               causality="independent", variability="continuous", declaredType="s",
               description="Simulation time")
    vr_of = {}
    for vr, var in block.variables.items():
        vr_of[var.name] = vr
        attrs = {"name": var.name, "valueReference": str(vr)}
        if var.description:
            attrs["description"] = var.description
        attrs.update(causality=var.causality, variability=var.variability)
        if var.causality != "output":
            attrs["start"] = _number(var.kind, var.getter() if var.start is None else var.start)
        if var.kind == "real":
            attrs["declaredType"] = var.unit
        SubElement(variables, TYPES[var.kind], attrs)

    structure = SubElement(root, "ModelStructure")
    outputs = [v for v in block.variables.values() if v.causality == "output"]
    for tag in ("Output", "InitialUnknown"):
        for var in outputs:
            attrs = {"valueReference": str(var.value_reference),
                     "dependencies": " ".join(str(vr_of[d]) for d in var.depends_on)}
            if var.depends_on:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in var.depends_on)
            SubElement(structure, tag, attrs)
    # FMI 3.0 puts the model's annotations last (FMI 2.0's VendorAnnotations come before)
    annotation = SubElement(SubElement(root, "Annotations"), "Annotation",
                            type=block.STEP_ANNOTATION_TOOL)
    SubElement(annotation, "StepConstraint", block.step_constraint_attributes())
    indent(root, "  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode").encode() + b"\n"
