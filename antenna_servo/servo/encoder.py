"""The axis encoder as the servo's users speak of it: counts, and 'counts' as a stimulus unit.

Hill 1988: the encoder reads 2^20 counts per revolution (Table 1; the limit cycle of Fig. 9
starts from a 3-count position step).  The resolution is the structure block's
`counts_per_rev` (the encoder sits in the structure, Fig. 7), else the controller's, as the
loaded system applies it (parameter set and overrides included).
"""
import math

from antenna_servo.fmi.units import make_unit

#: blocks that carry the encoder resolution, in the order they are asked
ENCODER_BLOCKS = ("structure", "controller")
NAMES = ("counts", "count", "cnt")


def parameter(system, component, name):
    """The value `system` applies to component.name (bindings, then the FMU's start), or None."""
    if component not in system.components:
        return None
    applied = system.parameters.get(component, {})
    if name in applied:
        return float(applied[name])
    v = system.infos[component].variables.get(name)
    return None if v is None or v.start is None else float(v.start)


def counts_per_rev(system):
    """Encoder counts per revolution [count] of the loaded system, or None if it has no encoder."""
    for block in ENCODER_BLOCKS:
        value = parameter(system, block, "counts_per_rev")
        if value is not None:
            return value
    return None


def count_angle(system):
    """One encoder count as an angle [rad], or None."""
    n = counts_per_rev(system)
    return None if n is None else 2 * math.pi / n


def units(system):
    """{'counts', 'count', 'cnt': one encoder count as an angle} for stimulus values
    (`position_command=step:3counts@0`), or {} for a system without the servo's encoder."""
    a = count_angle(system)
    if a is None:
        return {}
    return {name: make_unit(name, a, rad=1) for name in NAMES}
