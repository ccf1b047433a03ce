"""Rate-loop amplifier of the 70-m antenna servo (Hill 1988, Fig. 3 and appendix).

Signal path (azimuth values, positive gains with an explicit negative-feedback sum):

  V_RC --[rate/acceleration limiter]--> V_RL
  omega_m --[tach network 0.04852*1006/(s+1006) V per rad/s]--> V_AT
  e = k_c*V_RL - V_AT,  k_c = (R65+R66)/R15 = 1.2801
  V_RA = 7.61 (s+5.0)(s+4.47)/((s+0.238)(s+82.4)) e      (lead network x compensation)
  i    = 1217/(s+303) V_RA   [mA],  output clamped at +-10 mA [assumed]

Limiter (appendix V, Fig. A-4): an acceleration amplifier of gain 1001 whose
output is clamped at +-7.5 V by zeners feeds an integrator R_IN*C24 = 1.925 s;
the rate limiter across C24 holds V_RL within +-4.87 V (0.25 deg/s).  So
    dV_RL/dt = clamp(1001 (V_RC - V_RL), +-7.5) / 1.925,   |V_RL| <= 4.87
a first-order lag at 1001/1.925 = 520 rad/s for small signals, slewing at
7.5/1.925 = 3.896 V/s (0.2 deg/s^2) for large ones.  The amplifier's own
6280 rad/s pole is left out (it moves the 520 rad/s pole to 572 rad/s and is
far above anything the loop responds to).

Integration: with the inputs held over a step (zero-order hold), each regime of
the limiter -- linear, slewing up/down, clamped -- makes the whole block
linear with constant inputs, and V_RL's own trajectory is analytic.  So a step
is split exactly at the limiter's regime changes and each piece is advanced
with the exact discretization of that regime.  No integration error, whatever
the step.
"""
import math

import numpy as np

from lti import DiscretizationCache, discretize

LINEAR, SLEW_UP, SLEW_DOWN, CLAMPED = range(4)

AZIMUTH = {
    "k_c": 1.2801,
    "limiter_gain": 1001.0,
    "limiter_time_constant": 1.925,
    "acceleration_clamp": 7.5,
    "rate_clamp": 4.87,
    "tach_gain": 0.04852,
    "tach_pole": 1006.0,
    "comp_gain": 7.61,
    "comp_zero_1": 5.0,
    "comp_zero_2": 4.47,
    "comp_pole_1": 0.238,
    "comp_pole_2": 82.4,
    "driver_gain": 1217.0,
    "driver_pole": 303.0,
    "current_limit": 10.0,
}
# Elevation: the appendix gives a lead-network pole of 84.01 rad/s for EL.
ELEVATION = dict(AZIMUTH, comp_pole_2=84.01)


class Amplifier:
    """State z = [V_RL, V_AT, xc1, xc2, i]; inputs [V_RC, omega_m]."""

    def __init__(self, k_c, limiter_gain, limiter_time_constant, acceleration_clamp, rate_clamp,
                 tach_gain, tach_pole, comp_gain, comp_zero_1, comp_zero_2, comp_pole_1,
                 comp_pole_2, driver_gain, driver_pole, current_limit):
        self.a_lim = limiter_gain / limiter_time_constant     # small-signal pole [rad/s]
        self.slew = acceleration_clamp / limiter_time_constant  # [V/s]
        self.delta = self.slew / self.a_lim                    # error at which slewing starts [V]
        self.rate_clamp = rate_clamp
        self.current_limit = current_limit
        self.k_c = k_c
        self.tach_gain = tach_gain

        b1, b0 = comp_zero_1 + comp_zero_2, comp_zero_1 * comp_zero_2
        a1, a0 = comp_pole_1 + comp_pole_2, comp_pole_1 * comp_pole_2
        g, gd = comp_gain, driver_gain
        base = np.zeros((5, 5))
        base[1, 1] = -tach_pole
        base[2, 3] = 1.0
        base[3, :] = [k_c, -1.0, -a0, -a1, 0.0]
        base[4, :] = [gd * g * k_c, -gd * g, gd * g * (b0 - a0), gd * g * (b1 - a1), -driver_pole]
        bu = np.zeros((5, 3))
        bu[1, 1] = tach_pole * tach_gain
        self.regimes = []
        for regime in (LINEAR, SLEW_UP, SLEW_DOWN, CLAMPED):
            a, b = base.copy(), bu.copy()
            if regime == LINEAR:
                a[0, 0], b[0, 0] = -self.a_lim, self.a_lim
            elif regime == SLEW_UP:
                b[0, 2] = self.slew
            elif regime == SLEW_DOWN:
                b[0, 2] = -self.slew
            self.regimes.append(DiscretizationCache(a, b))
        # zu = [z; V_RC; omega_m; 1]: a whole step in one regime is one product [Ad Bd] zu.
        self._zu = np.zeros(8)
        self._zu[7] = 1.0
        self.z = self._zu[:5]
        self._u = self._zu[5:]
        self._next = np.zeros(5)
        self._full = {}

    def _full_step(self, regime, h):
        key = (regime, h)
        m = self._full.get(key)
        if m is None:
            ad, bd = self.regimes[regime].get(h)
            m = np.ascontiguousarray(np.hstack([ad, bd]))
            if len(self._full) > 16:
                self._full.clear()
            self._full[key] = m
        return m

    # -------------------------------------------------------------- limiter
    def _regime(self, v, v_rc):
        lim = self.rate_clamp
        if (v >= lim and v_rc >= lim) or (v <= -lim and v_rc <= -lim):
            return CLAMPED
        tol = self.delta * (1 + 1e-9)
        dv = v_rc - v
        if dv > tol:
            return SLEW_UP
        if dv < -tol:
            return SLEW_DOWN
        return LINEAR

    def _segment(self, regime, v, v_rc, remaining):
        """(duration, V_RL at its end or None) of the piece of this regime."""
        lim, s = self.rate_clamp, self.slew
        if regime == SLEW_UP:
            to_linear = (v_rc - self.delta - v) / s
            to_clamp = (lim - v) / s
            if to_clamp <= to_linear:
                return (to_clamp, lim) if to_clamp < remaining else (remaining, None)
            return (to_linear, v_rc - self.delta) if to_linear < remaining else (remaining, None)
        if regime == SLEW_DOWN:
            to_linear = (v - (v_rc + self.delta)) / s
            to_clamp = (v + lim) / s
            if to_clamp <= to_linear:
                return (to_clamp, -lim) if to_clamp < remaining else (remaining, None)
            return (to_linear, v_rc + self.delta) if to_linear < remaining else (remaining, None)
        if regime == LINEAR and abs(v_rc) > lim and abs(v) < lim:
            edge = math.copysign(lim, v_rc)
            if (v_rc - v) * (edge - v) > 0:   # moving towards the edge it will reach
                t_edge = math.log((v - v_rc) / (edge - v_rc)) / self.a_lim
                if t_edge < remaining:
                    return (t_edge, edge)
        return (remaining, None)

    # ------------------------------------------------------------ stepping
    def step(self, v_rc, omega_m, h):
        """Advance by h [s] with V_RC [V] and omega_m [rad/s] held."""
        u = self._u
        u[0], u[1] = v_rc, omega_m
        regime = self._regime(self.z[0], v_rc)
        duration, v_end = self._segment(regime, self.z[0], v_rc, h)
        if duration == h:       # the usual case: no regime change inside the step
            np.dot(self._full_step(regime, h), self._zu, out=self._next)
            self.z[:] = self._next
            return
        remaining = h
        for _ in range(8):     # at most slew -> linear -> clamp and back within one step
            regime = self._regime(self.z[0], v_rc)
            duration, v_end = self._segment(regime, self.z[0], v_rc, remaining)
            if duration > 0:
                cache = self.regimes[regime]
                ad, bd = discretize(cache.a, cache.b, duration)
                self.z[:] = ad @ self.z + bd @ u
            if v_end is not None:
                self.z[0] = v_end   # land exactly on the regime boundary
            remaining -= duration
            if remaining <= 1e-15 * max(h, 1.0):
                break

    @property
    def valve_current(self):
        i, lim = self.z[4], self.current_limit
        return lim if i > lim else (-lim if i < -lim else i)

    @property
    def tach_voltage(self):
        return self.z[1]

    @property
    def limiter_voltage(self):
        return self.z[0]

    def get_state(self):
        return {"z": self.z.tolist()}

    def set_state(self, s):
        self.z[:] = s["z"]
