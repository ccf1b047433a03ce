"""Loading the servo's SSP system with the servo's own stimulus units (encoder counts)."""
from antenna_servo.orchestrator.system import load as _load

from . import encoder


def load(path, parameter_set=None, swaps=None, parameters=None, port_maps=None):
    """orchestrator.system.load, with 'counts' (encoder.units) defined for stimuli."""
    return _load(path, parameter_set=parameter_set, swaps=swaps, parameters=parameters,
                 port_maps=port_maps, units=encoder.units)
