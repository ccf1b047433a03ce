"""The names hosts and documents share: SSP 1.0 and OSP namespaces, annotation types, MIME type.

The SSP builder writes them and the master reads them, from here.  The FMUs write the step
annotation's name themselves (fmus/common/servo_block.py, vendored into each FMU, imports nothing
of the host).
"""

#: SSP namespaces by their usual prefix (SSP 2.0 keeps SSP 1.0's), and OSP's annotation namespace as 'osp'
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
OSP_NS = NS["osp"]
#: ssc:Annotation type of OSP's annotations (osp:FixedStepAlgorithm, osp:StepSizeHint)
OSP_ANNOTATION = "com.opensimulationplatform"
#: this project's step-constraint annotation: a VendorAnnotations Tool in a modelDescription,
#: an ssc:Annotation type in an SSD
STEP_ANNOTATION = "org.antenna-servo.step-constraints"
#: the SSD component type of an FMU
FMU_TYPE = "application/x-fmu-sharedlibrary"


def q(prefix, tag):
    """`tag` in the namespace of `prefix`, as ElementTree spells it ('{uri}tag')."""
    return f"{{{NS[prefix]}}}{tag}"
