"""The blocks' own physics modules, imported under private names.

pythonfmu loads every FMU's modules into the host interpreter by module name
and the first module of a name wins; importing fmus/<block>/<module>.py here
under its plain name would make a later-loaded FMU run this copy.  A private
name keeps the two apart while still running the very same source.
"""
import copy
import importlib.util
import os
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]
FMU_SOURCES = PACKAGE / "fmus"
# the built FMUs and package: the checkout's build/, or ANTENNA_SERVO_BUILD (the installed
# `antenna-servo validate` points it at ./build)
BUILD = Path(os.environ.get("ANTENNA_SERVO_BUILD") or PACKAGE.parent / "build")
BUILD_FMUS = BUILD / "fmus"

_FILES = {
    "controller_law": "controller/controller_law.py",
    "dac_quantizer": "controller/dac_quantizer.py",
    "amplifier_circuit": "amplifier/amplifier_circuit.py",
    "valve_flow": "hydraulics/valve_flow.py",
    "motor_dynamics": "hydraulics/motor_dynamics.py",
    "structure_dynamics": "structure/structure_dynamics.py",
}
_LOADED = {}


def module(name):
    """The physics module `name` (e.g. "motor_dynamics"), loaded once under a private name."""
    if name not in _LOADED:
        common = str(FMU_SOURCES / "common")      # for `from lti import ...`
        if common not in sys.path:
            sys.path.append(common)
        spec = importlib.util.spec_from_file_location(f"_validation_{name}",
                                                      FMU_SOURCES / _FILES[name])
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _LOADED[name] = mod
    return _LOADED[name]


# block -> physics module holding its AZIMUTH / ELEVATION parameter dicts
_AXIS_MODULES = {"amplifier": "amplifier_circuit", "valve": "valve_flow",
                 "motor": "motor_dynamics", "structure": "structure_dynamics"}


def axis_parameters(block, axis="az"):
    """A fresh copy of one block's parameter dict in a parameter set: 'az', 'el' or any name
    of servo_package.topology.PARAMETER_SETS ('az_appendix', 'fig9', 'dss14'), as the package has it."""
    from antenna_servo.servo_package.topology import PARAMETER_SETS
    if axis not in PARAMETER_SETS:
        raise ValueError(f"unknown parameter set '{axis}' (known: {', '.join(PARAMETER_SETS)})")
    base, tables, _ = PARAMETER_SETS[axis]
    name = tables.get(block, {"az": "AZIMUTH", "el": "ELEVATION"}[base])
    return copy.deepcopy(getattr(module(_AXIS_MODULES[block]), name))


# DAC values the FMU uses by default (dac.py): 19.48 V/(deg/s) [paper], 12 bits, +-10 V [assumed].
DAC_DEFAULTS = {"scale": 19.48, "bits": 12, "full_scale": 10.0}
