"""FMU: digital-to-analog converter of the rate command."""
from fmu_glue import ServoSlave
from dac_quantizer import Dac


class DAC(ServoSlave):
    """Memoryless quantizer: the output feeds through from the input at any time."""

    STEP_KIND = "memoryless"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "dac"
        self.description = "Rate-command digital-to-analog converter"
        self.input("rate_command", 0.0, "deg/s", "Axis rate command from the controller")
        self.output("voltage", "V", "Rate-command voltage V_RC", ("rate_command",), getter=self._get_voltage)
        self.parameter("scale", 19.48, "V.s/deg", "Volts per deg/s of axis rate [paper, appendix V]", "positive")
        self.parameter("bits", 12, "1", "Resolution in bits [assumed]", "positive", integer=True)
        self.parameter("full_scale", 10.0, "V", "Bipolar range +-full_scale [assumed]", "positive")

    def build_model(self):
        p = self.params
        return Dac(p["scale"], p["bits"], p["full_scale"])

    def _get_voltage(self):
        if self.model is None:
            return 0.0
        return self.model.convert(self.rate_command)

    def advance(self, t, h):
        pass
