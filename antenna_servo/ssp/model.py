"""The system model read from an SSP: plain dataclasses, no FMI calls.

Names follow the SSD: a component is an SSD Component element; a connector
is (element, name) with element None for the system's own connectors;
parameter names are hierarchical, '<component>.<variable>'.
"""
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from ..fmi.units import UnitTable


@dataclass
class Connector:
    name: str
    kind: str                      # input | output | parameter | calculatedParameter | inout
    type: Optional[str] = None     # Real | Integer | Boolean | String | Enumeration | Binary; None = from FMU
    unit: Optional[str] = None     # unit name; None = from the FMU (component) or the connected ones
    ssp_type: Optional[str] = None  # the type element as written (SSP 2.0: Float64, Int32, ...)


@dataclass
class Transformation:
    """ssc:LinearTransformation: target = factor * source + offset."""
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class Connection:
    start_element: Optional[str]   # None = the system
    start_connector: str
    end_element: Optional[str]
    end_connector: str
    transformation: Optional[Transformation] = None
    suppress_unit_conversion: bool = False

    @property
    def label(self):
        a = f"{self.start_element}.{self.start_connector}" if self.start_element else self.start_connector
        b = f"{self.end_element}.{self.end_connector}" if self.end_element else self.end_connector
        return f"{a} -> {b}"


@dataclass
class ParameterValue:
    name: str                      # hierarchical name '<component>.<variable>'
    type: str                      # Real | Integer | Boolean | String | Enumeration
    value: object
    unit: Optional[str] = None
    origin: str = ""               # file (and element) it came from, for messages
    description: str = ""          # the ssv:Parameter's own (e.g. "[derived: how]")
    ssp_type: Optional[str] = None  # the type element as written (SSP 2.0: Float64, Int32, ...)


@dataclass
class Binding:
    """An ssd:ParameterBinding, resolved to a list of parameter values."""
    element: Optional[str]         # None = system level
    source: Optional[Path]         # .ssv file, None when inline
    values: list = field(default_factory=list)
    name: Optional[str] = None     # an inline set's ssv:ParameterSet name (as written)


@dataclass
class ComponentSpec:
    name: str
    source: Path                   # the FMU file
    connectors: dict = field(default_factory=dict)   # name -> Connector
    implementation: str = "any"
    bindings: list = field(default_factory=list)
    #: the step constraint the SSD's annotations give it: (kind, value s, where), or None
    step_constraint: Optional[tuple] = None
    #: annotations a writer adds as they are: [(ssc:Annotation type, element tag, attributes)]
    annotations: list = field(default_factory=list)


@dataclass
class SystemSpec:
    name: str
    ssd_file: Path
    connectors: dict = field(default_factory=dict)    # system connectors, name -> Connector
    components: dict = field(default_factory=dict)    # name -> ComponentSpec (document order)
    connections: list = field(default_factory=list)
    bindings: list = field(default_factory=list)      # system-level bindings
    units: UnitTable = field(default_factory=UnitTable)
    start_time: Optional[float] = None
    stop_time: Optional[float] = None
    base_step: Optional[float] = None   # osp:FixedStepAlgorithm baseStepSize (s), if given
    parameter_sets: dict = field(default_factory=dict)  # name -> .ssv path found in the package
    source: Optional[Path] = None  # what the user gave: .ssp, folder or .ssd
    description: str = ""          # the ssd:System's description
    #: the DefaultExperiment's annotations a writer adds besides osp:FixedStepAlgorithm
    annotations: list = field(default_factory=list)
