"""A hardware-tuned servovalve: second-order roll-off and a tabulated flow curve.

Same interface as the project's valve (current in, no-load flow out), different structure:

* roll-off: x'' + 2 zeta wn x' + wn^2 x = wn^2 i   (a measured valve's response is closer to
  second order than to the single lag of Hill's Fig. 4); wn = 250 rad/s, zeta = 0.7 [assumed,
  stand-in for a test-stand fit];
* hysteresis (backlash) and deadband of the spool, as in the basic valve;
* flow = piecewise-linear interpolation of a measured flow-versus-current table, extrapolated
  with the end slopes.  The default table is 38.3 in^3/s/mA at null falling by 8 % at +-10 mA,
  the typical gain droop of a flow-control valve at large openings [assumed].

The second-order response overshoots inside a step, so the backlash is applied at four
sub-steps per communication step rather than at its end only.
"""
import bisect

from lti import DiscretizationCache

CURRENTS = [-10.0, -7.5, -5.0, -2.5, 0.0, 2.5, 5.0, 7.5, 10.0]


def default_flows(gain=38.3, droop=0.08):
    return [gain * i * (1.0 - droop * (i / 10.0) ** 2) for i in CURRENTS]


DEFAULTS = {"rolloff_frequency": 250.0, "rolloff_damping": 0.7, "hysteresis": 0.0, "deadband": 0.0,
            "table_current": CURRENTS, "table_flow": default_flows()}
SUBSTEPS = 4


class MeasuredValve:
    def __init__(self, rolloff_frequency, rolloff_damping, hysteresis, deadband, table_current,
                 table_flow):
        if any(b <= a for a, b in zip(table_current, table_current[1:])):
            raise ValueError("parameter 'table_current' must be strictly increasing")
        wn, zeta = rolloff_frequency, rolloff_damping
        self.lag = DiscretizationCache([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]], [[0.0], [wn * wn]])
        self.currents = list(table_current)
        self.flows = list(table_flow)
        self.half_hysteresis = hysteresis / 2.0
        self.half_deadband = deadband / 2.0
        self.x, self.xd = 0.0, 0.0        # roll-off output [mA] and its rate [mA/s]
        self.spool = 0.0
        self._coef = {}

    def _coefficients(self, h):
        c = self._coef.get(h)
        if c is None:
            ad, bd = self.lag.get(h / SUBSTEPS)
            c = self._coef[h] = (*ad.ravel().tolist(), *bd.ravel().tolist())
        return c

    def step(self, current, h):
        a00, a01, a10, a11, b0, b1 = self._coefficients(h)
        x, xd, spool, hw = self.x, self.xd, self.spool, self.half_hysteresis
        for _ in range(SUBSTEPS):
            x, xd = a00 * x + a01 * xd + b0 * current, a10 * x + a11 * xd + b1 * current
            if x > spool + hw:
                spool = x - hw
            elif x < spool - hw:
                spool = x + hw
        self.x, self.xd, self.spool = x, xd, spool

    def flow_at(self, current):
        c, f = self.currents, self.flows
        k = min(max(bisect.bisect_right(c, current), 1), len(c) - 1)
        slope = (f[k] - f[k - 1]) / (c[k] - c[k - 1])
        return f[k - 1] + slope * (current - c[k - 1])

    @property
    def flow(self):
        s, d = self.spool, self.half_deadband
        effective = s - d if s > d else (s + d if s < -d else 0.0)
        return self.flow_at(effective) - self.flow_at(0.0) if effective else 0.0

    def get_state(self):
        return {"x": self.x, "xd": self.xd, "spool": self.spool}

    def set_state(self, s):
        self.x, self.xd, self.spool = s["x"], s["xd"], s["spool"]



