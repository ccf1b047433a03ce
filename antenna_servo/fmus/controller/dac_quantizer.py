"""Digital-to-analog converter of the rate command (Hill 1988, Fig. 1: a quantizer).

Scale 19.48 V per deg/s of axis rate [paper, appendix V].  Resolution and range
are not in the paper: 12 bits bipolar over +-10 V [assumed].  Codes run from
-2^(bits-1) to 2^(bits-1)-1 (two's complement), one code = 2*full_scale/2^bits,
and the input is rounded to the nearest code.
"""
import math


class Dac:
    def __init__(self, scale, bits, full_scale):
        if not 1 <= bits <= 32:
            raise ValueError(f"parameter 'bits' = {bits} must be between 1 and 32")
        self.scale = scale
        self.lsb = 2.0 * full_scale / 2 ** bits
        self.code_min = -(2 ** (bits - 1))
        self.code_max = 2 ** (bits - 1) - 1

    def convert(self, rate_command):
        """Output voltage [V] for a rate command [deg/s]."""
        code = math.floor(rate_command * self.scale / self.lsb + 0.5)
        if code > self.code_max:
            code = self.code_max
        elif code < self.code_min:
            code = self.code_min
        return code * self.lsb

    def get_state(self):
        return {}      # memoryless

    def set_state(self, s):
        pass
