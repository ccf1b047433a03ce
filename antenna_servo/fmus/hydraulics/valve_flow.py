"""Hydraulic servovalve (Hill 1988, Figs. 4-5): roll-off lag -> hysteresis -> deadband -> flow gain.

* Roll-off: a first-order lag on the coil current, time constant 1/200 s [assumed].
* Hysteresis: backlash of full width `hysteresis` [mA] (spool friction); the
  output moves only once the lagged current has travelled half the width past it.
* Deadband: full width `deadband` [mA] (underlapped spool faces), centred on 0.
* Flow gain K_V = 38.3 in^3/s per mA [paper].  The flow reduction due to load
  pressure is in the motor's leakage term (the paper's choice), so the valve
  output is no-load flow.
The paper's limit-cycle run used the linear valve: hysteresis = deadband = 0.

With the current held over a step the lag's output is monotonic, so applying
the backlash to its value at the end of the step is exact.
"""
import math

AZIMUTH = {"flow_gain": 38.3, "rolloff_time_constant": 1.0 / 200.0,
           "hysteresis": 0.0, "deadband": 0.0}
ELEVATION = dict(AZIMUTH)


class Valve:
    def __init__(self, flow_gain, rolloff_time_constant, hysteresis, deadband):
        self.flow_gain = flow_gain
        self.tau = rolloff_time_constant
        self.half_hysteresis = hysteresis / 2.0
        self.half_deadband = deadband / 2.0
        self.lagged = 0.0     # roll-off output [mA]
        self.spool = 0.0      # backlash output [mA]
        self._decay = {}

    def step(self, current, h):
        decay = self._decay.get(h)
        if decay is None:
            decay = self._decay[h] = math.exp(-h / self.tau)
            if len(self._decay) > 8:
                self._decay.pop(next(iter(self._decay)))
        self.lagged = current + (self.lagged - current) * decay
        hw = self.half_hysteresis
        if self.lagged > self.spool + hw:
            self.spool = self.lagged - hw
        elif self.lagged < self.spool - hw:
            self.spool = self.lagged + hw

    @property
    def effective_current(self):
        """Spool position after the deadband, in mA of equivalent current."""
        s, d = self.spool, self.half_deadband
        if s > d:
            return s - d
        if s < -d:
            return s + d
        return 0.0

    @property
    def flow(self):
        return self.flow_gain * self.effective_current

    def get_state(self):
        return {"lagged": self.lagged, "spool": self.spool}

    def set_state(self, s):
        self.lagged, self.spool = s["lagged"], s["spool"]
