"""The one factory of slaves: the binding that fits an FMU's fmiVersion (slave.py)."""
from .fmi3_instance import Instance3
from .instance import Instance
from .model_description import read_fmu

#: fmiVersion -> the binding of the slave contract
BINDINGS = {"2.0": Instance, "3.0": Instance3}


def binding(info):
    return BINDINGS[info.fmi_version]


def instantiate(info, name, logging_on=True):
    """An instantiated co-simulation slave of the FMU `info` (model_description.FmuInfo)."""
    return binding(info)(info, name, logging_on)


def open_slave(path, name, logging_on=True):
    """An instantiated slave of the FMU at `path`, FMI 2.0 or 3.0; close it with `close()` or
    a `with` block."""
    return instantiate(read_fmu(path), name, logging_on)
