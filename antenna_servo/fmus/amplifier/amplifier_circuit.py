"""Rate-loop amplifier of the 70-m antenna servo (Hill 1988, Fig. 3 and appendix).

Signal path (positive gains with an explicit negative-feedback sum):

  V_RC --[rate/acceleration limiter]--> V_RL
  omega_m --[tach network tach_gain*p_T/(s+p_T) V per rad/s]--> V_AT
  e = k_c*V_RL - V_AT,  k_c = (R65+R66)/R15 = 1.2801
  V_RA = K (s+z1)(s+z2)/((s+p1)(s+p2)) e                  (lead network x compensation)
  i    = g_D/(s+p_D) V_RA   [mA],  output clamped at +-10 mA [assumed]

Parameter sets (why each exists: docs/model.md):

* FIG3 -- the report's own simulation diagram (Fig. 3): 464/(s+464),
  16(s+5)/(s+80) x 0.4494(s+4.4)/(s+0.24), 1200/(s+300).  DC rate-loop gain
  39.98, the report's K_DC = 40.  What the report's simulations (Fig. 9) ran:
  the azimuth default (AZIMUTH).  464 rad/s is a different tachometer pole
  from the appendix's 1006 rad/s, not a rounding of it.
* APPENDIX_AZIMUTH -- derived in the appendix from the schematic's component
  values: 1006 rad/s, 7.61(s+5)(s+4.47)/((s+0.238)(s+82.4)), 1217/(s+303).
  DC rate-loop gain 42.26.  Kept as the named alternative (set `az_appendix`).
* APPENDIX_ELEVATION -- the appendix formulas evaluated for the elevation
  column (appendix_network("el"): R_M = 7.847 kOhm, PL1 = 84.01): tachometer
  pole 1163 rad/s, compensation gain 7.770.  The report has no elevation
  simulation diagram, so this is the elevation default (ELEVATION).
* LINEAR_AZIMUTH -- FIG3 with the limiters and the current clamp out of reach:
  the "linear dynamic equivalent" amplifier of the report's Fig. 9 run.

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

# Shared by every set [paper, appendix V and I]: limiter, V_AT calibration; clamp [assumed].
_COMMON = {
    "k_c": 1.2801,
    "limiter_gain": 1001.0,
    "limiter_time_constant": 1.925,
    "acceleration_clamp": 7.5,
    "rate_clamp": 4.87,
    "tach_gain": 0.04852,
}

# Fig. 3, the report's simulation diagram [paper].
FIG3 = dict(
    _COMMON,
    tach_pole=464.0,
    comp_gain=16.0 * 0.4494,          # lead network 16(s+5)/(s+80) x amplifier 0.4494(s+4.4)/(s+0.24)
    comp_zero_1=5.0,
    comp_zero_2=4.4,
    comp_pole_1=0.24,
    comp_pole_2=80.0,
    driver_gain=1200.0,
    driver_pole=300.0,
    current_limit=10.0,
)

# The appendix's azimuth transfer functions [paper].
APPENDIX_AZIMUTH = dict(
    _COMMON,
    tach_pole=1006.0,
    comp_gain=7.61,
    comp_zero_1=5.0,
    comp_zero_2=4.47,
    comp_pole_1=0.238,
    comp_pole_2=82.4,
    driver_gain=1217.0,
    driver_pole=303.0,
    current_limit=10.0,
)

# ---- the appendix's circuit formulas (sections I-II), per axis -------------------------------
# Component values [paper, appendix and Figs. ]: ohm, farad.  C40 is not legible in
# the OCR; 0.15 uF reproduces the appendix's zero Z1 = -297 exactly.
CIRCUIT = {"R_ST": 56.2e3 + 8.25e3 / 4,   # R62 in series with the four 8.25 k tachometer resistors
           "R63": 40.0e3, "R64": 51.1e3, "R65": 909e3, "R66": 51.1e3, "R53": 442e3,
           "C40": 0.15e-6, "C41": 0.15e-6, "C42": 0.22e-6}
METER_RESISTANCE = {"az": 9.73e3, "el": 7.847e3}    # R_M [paper]


def appendix_network(axis, r_m=None, c=CIRCUIT):
    """The appendix's tachometer-network and lead-network numbers for one axis.

    r_m: equivalent meter shunt resistance R_M [ohm] (default the paper's, per axis).
    Returns a dict (rad/s, ohm): P1, P2 (tachometer filter poles, roots of the appendix's
    quadratic with R1 = (R_ST^-1 + R_M^-1)^-1), Z1 (its zero), PL1, ZL1 (lead pole and zero
    with the source resistance R_s = [R_ST^-1 + R_M^-1 + (R63+R64)^-1]^-1), R_s, and
    hf_gain = R53 / (R_s + R66), the high-frequency gain of the compensation.
    Poles and zeros are returned as positive magnitudes (s = -value).
    """
    r_m = METER_RESISTANCE[axis] if r_m is None else r_m
    r1 = 1.0 / (1.0 / c["R_ST"] + 1.0 / r_m)
    r63, r64, c40, c41 = c["R63"], c["R64"], c["C40"], c["C41"]
    b = (1.0 / r1 + 1.0 / r63) / c41 + (1.0 / r63 + 1.0 / r64) / c40
    q = (r1 + r63 + r64) / (r1 * r63 * r64 * c41 * c40)
    root = math.sqrt(b * b - 4.0 * q)
    r_s = 1.0 / (1.0 / c["R_ST"] + 1.0 / r_m + 1.0 / (r63 + r64))
    r65, r66, c42 = c["R65"], c["R66"], c["C42"]
    return {"P1": (b - root) / 2.0, "P2": (b + root) / 2.0, "Z1": (1.0 / r63 + 1.0 / r64) / c40,
            "PL1": (r_s + r65 + r66) / ((r_s + r66) * r65 * c42), "ZL1": 1.0 / (r65 * c42),
            "R_s": r_s, "hf_gain": c["R53"] / (r_s + r66)}


def _appendix_elevation():
    """The appendix set for EL: the formulas' EL/AZ ratios applied to the paper's AZ numbers.

    The formula's AZ gain R53/(R_s+R66) is 7.52, 1.1 % below the appendix's 7.61 (a component
    value the OCR does not resolve), so the gain is carried over as a ratio; the tachometer pole
    is the quadratic's root itself (1005.5 for AZ against the paper's 1006)."""
    az, el = appendix_network("az"), appendix_network("el")
    return dict(APPENDIX_AZIMUTH,
                tach_pole=float(round(el["P2"])),
                comp_gain=round(APPENDIX_AZIMUTH["comp_gain"] * el["hf_gain"] / az["hf_gain"], 3),
                comp_pole_2=84.01)    # [paper: PL1 = -84.01 for elevation]


APPENDIX_ELEVATION = _appendix_elevation()


def _elevation_derivations():
    az, el = appendix_network("az"), appendix_network("el")
    ratio = el["hf_gain"] / az["hf_gain"]
    return {
        "tach_pole": f"[derived: the larger root of the appendix's tachometer-network quadratic "
                     f"with the EL meter resistance R_M = 7.847 kOhm, {el['P2']:.1f} rad/s; the "
                     f"same formula gives {az['P2']:.1f} for AZ, the paper's 1006]",
        "comp_gain": f"[derived: the appendix's AZ 7.61 x the formula's EL/AZ ratio of "
                     f"R53/(R_s+R66), {ratio:.4f}; the formula alone gives {el['hf_gain']:.3f}]",
    }


#: {table: {parameter: "[derived: how]"}} for values neither read from the paper nor assumed
#: (the SSP builder writes them into each set's parameter descriptions)
DERIVED = {"APPENDIX_ELEVATION": _elevation_derivations()}

# Fig. 9 was run with "linear dynamic equivalents": limiters and current clamp out of reach.
LINEAR_AZIMUTH = dict(FIG3, acceleration_clamp=1e6, rate_clamp=1e6, current_limit=1e6)

AZIMUTH = FIG3                  # the report's simulations used Fig. 3
ELEVATION = APPENDIX_ELEVATION  # the report simulates no elevation case
DERIVED["ELEVATION"] = DERIVED["APPENDIX_ELEVATION"]


class Amplifier:
    """State z = [V_RL, V_AT, xc1, xc2, i]; inputs [V_RC, omega_m]."""

    def __init__(self, k_c, limiter_gain, limiter_time_constant, acceleration_clamp, rate_clamp,
                 tach_gain, tach_pole, comp_gain, comp_zero_1, comp_zero_2, comp_pole_1,
                 comp_pole_2, driver_gain, driver_pole, current_limit):
        self.a_lim = limiter_gain / limiter_time_constant     # small-signal pole [rad/s]
        self.slew = acceleration_clamp / limiter_time_constant  # [V/s]
        self.delta = self.slew / self.a_lim                    # error at which slewing starts [V]
        self._slew_tol = self.delta * (1 + 1e-9)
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
        # The state as plain floats: a 5-state step is cheaper unrolled than as numpy calls.
        self.z0 = self.z1 = self.z2 = self.z3 = self.z4 = 0.0
        self._full = [{} for _ in self.regimes]    # per regime: step length -> coefficients

    # [Ad Bd] entries (row, column of zu = [z; V_RC; omega_m; 1]) that are zero in exact
    # arithmetic: the limiter (z0) and the tachometer filter (z1) are scalar lags of their own
    # inputs, and the driver current (z4) feeds nothing back.  expm leaves rounding noise of
    # ~1e-16 in some of them; step() leaves them out.
    STRUCTURAL_ZEROS = ((0, 1), (0, 2), (0, 3), (0, 4), (0, 6), (1, 0), (1, 2), (1, 3), (1, 4),
                        (1, 5), (1, 7), (2, 4), (3, 4))

    def _full_step(self, regime, h):
        """The nonzero entries of [Ad Bd] of a whole step h in one regime, as floats in the
        order step() unpacks them."""
        ad, bd = self.regimes[regime].get(h)
        m = np.hstack([ad, bd])
        skip = set(self.STRUCTURAL_ZEROS)
        cache = self._full[regime]
        if len(cache) > 8:
            cache.clear()
        coef = cache[h] = tuple(float(m[i, j]) for i in range(5) for j in range(8)
                                if (i, j) not in skip)
        return coef

    # -------------------------------------------------------------- limiter
    def _regime(self, v, v_rc):
        lim = self.rate_clamp
        if (v >= lim and v_rc >= lim) or (v <= -lim and v_rc <= -lim):
            return CLAMPED
        tol = self._slew_tol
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
        z0 = self.z0
        regime = self._regime(z0, v_rc)
        if regime == SLEW_UP or regime == SLEW_DOWN or (
                regime == LINEAR and (v_rc > self.rate_clamp or -v_rc > self.rate_clamp)):
            duration = self._segment(regime, z0, v_rc, h)[0]
        else:                   # clamped, or linear inside the clamp: one piece (_segment)
            duration = h
        if duration == h:       # the usual case: no regime change inside the step
            c = self._full[regime].get(h)
            if c is None:
                c = self._full_step(regime, h)
            (a00, b00, b02, a11, b11,
             a20, a21, a22, a23, b20, b21, b22, a30, a31, a32, a33, b30, b31, b32,
             a40, a41, a42, a43, a44, b40, b41, b42) = c
            z1, z2, z3 = self.z1, self.z2, self.z3
            self.z0 = a00 * z0 + b00 * v_rc + b02
            self.z1 = a11 * z1 + b11 * omega_m
            self.z2 = a20 * z0 + a21 * z1 + a22 * z2 + a23 * z3 + b20 * v_rc + b21 * omega_m + b22
            self.z3 = a30 * z0 + a31 * z1 + a32 * z2 + a33 * z3 + b30 * v_rc + b31 * omega_m + b32
            self.z4 = (a40 * z0 + a41 * z1 + a42 * z2 + a43 * z3 + a44 * self.z4
                       + b40 * v_rc + b41 * omega_m + b42)
            return
        z = np.array([z0, self.z1, self.z2, self.z3, self.z4])
        u = np.array([v_rc, omega_m, 1.0])
        remaining = h
        for _ in range(8):     # at most slew -> linear -> clamp and back within one step
            regime = self._regime(z[0], v_rc)
            duration, v_end = self._segment(regime, z[0], v_rc, remaining)
            if duration > 0:
                cache = self.regimes[regime]
                ad, bd = discretize(cache.a, cache.b, duration)
                z = ad @ z + bd @ u
            if v_end is not None:
                z[0] = v_end    # land exactly on the regime boundary
            remaining -= duration
            if remaining <= 1e-15 * max(h, 1.0):
                break
        self.z0, self.z1, self.z2, self.z3, self.z4 = z.tolist()

    @property
    def z(self):
        """The state [V_RL, V_AT, xc1, xc2, i] (a fresh list)."""
        return [self.z0, self.z1, self.z2, self.z3, self.z4]

    @property
    def valve_current(self):
        i, lim = self.z4, self.current_limit
        return lim if i > lim else (-lim if i < -lim else i)

    @property
    def tach_voltage(self):
        return self.z1

    @property
    def limiter_voltage(self):
        return self.z0

    def get_state(self):
        return {"z": self.z}

    def set_state(self, s):
        self.z0, self.z1, self.z2, self.z3, self.z4 = (float(v) for v in s["z"])
