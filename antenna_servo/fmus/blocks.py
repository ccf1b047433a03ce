"""The servo's blocks: the one registry (Hill 1988, Fig. 1, in signal-chain order).

Each block is one FMU built from its script and its physics module (paths relative to
fmus/), plus the data files it carries as resources.  `tables` says whether the physics
module holds the axis tables (AZIMUTH, ELEVATION, ...) that the parameter sets take.
Everything that lists the blocks (the FMU build, the SSP's components, the validation's
cross-check master, the benchmarks, the tests) reads them from here: the blocks are
defined in fmus/, the bottom of the package, so every layer above may import it.
"""
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Block:
    name: str
    script: str                          # the Fmi2Slave class's module
    physics: str                         # the plain physics module it calls
    data: tuple = field(default=())      # other build inputs carried as resources
    tables: bool = True                  # physics holds AZIMUTH / ELEVATION tables

    @property
    def modules(self):
        """Every file besides the script that goes into the FMU (relative to fmus/)."""
        return [self.physics, *self.data]


#: the controller's designed gains: a build input of the controller block, written on purpose
#: by `python -m antenna_servo.validation.controller_design --write`
CONTROLLER_GAINS = "controller/controller_gains.json"

BLOCKS = {b.name: b for b in (
    Block("controller", "controller/controller.py", "controller/controller_law.py",
          (CONTROLLER_GAINS,), tables=False),
    Block("dac", "controller/dac.py", "controller/dac_quantizer.py", tables=False),
    Block("amplifier", "amplifier/amplifier.py", "amplifier/amplifier_circuit.py"),
    Block("valve", "hydraulics/valve.py", "hydraulics/valve_flow.py"),
    Block("motor", "hydraulics/motor.py", "hydraulics/motor_dynamics.py"),
    Block("structure", "structure/structure.py", "structure/structure_dynamics.py"),
)}
#: the block names in signal-chain order
NAMES = tuple(BLOCKS)

#: hardware-tuned variants that can replace a block (built into <out>/variants/)
VARIANTS = {b.name: b for b in (
    Block("valve_measured", "variants/valve_measured.py", "variants/valve_measured_flow.py"),
)}
