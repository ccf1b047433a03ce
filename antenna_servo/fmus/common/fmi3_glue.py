"""The FMI 3.0 edition of the servo blocks: ServoBlock (servo_block.py) as it is.

The FMI 3.0 FMU runs the block through the native layer's adapter only (no pythonfmu at run
time); its modelDescription is written at build time from the same declarations by
fmus/fmi3_description.py.  The build vendors this file into every FMI 3.0 FMU under the name
the blocks import (<block>_glue), so a block script is the same for both editions.
"""
from servo_block import ServoBlock


class ServoSlave(ServoBlock):
    """A servo block as an FMI 3.0 co-simulation FMU (see module docstring)."""

    FMI_VERSION = "3.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.vars = self.variables       # what the native adapter reads
