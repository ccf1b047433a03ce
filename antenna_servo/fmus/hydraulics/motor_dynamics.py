"""Hydraulic motor with friction (Hill 1988, Fig. 6 and Table 1).

    C dP/dt   = Q - V w - D P                 P: differential pressure [psi]
    J dw/dt   = V P / 12 - T_R - T_b - T_f    w: motor shaft rate [rad/s]

V P is in in.lbf, /12 gives ft.lbf.  Q is the valve's no-load flow [in^3/s],
T_R the structure's reaction torque at the motor shaft [ft.lbf], T_f friction,
T_b a constant bias torque at the motor shaft [ft.lbf]: 0 by default; the
DSS-14 antenna of the report's Fig. 10 had "a small (150 psi) bias torque"
[paper, Sec. IV], i.e. 150 psi x V / 12 = 19.1 ft.lbf (set DSS14).  The
report gives no sign: positive T_b loads positive rotation like T_R, so the
pressure that holds it is +150 psi.
Values [paper]: V = 1.528 in^3/rad, C = 0.00314 in^3/psi, D/C = 0.60 1/s
(D = 0.001884 in^3/s/psi), J = 1.00 (AZ) / 0.664 (EL) ft.lbf.s^2, gear ratio
28730, Coulomb friction 44.57 ft.lbf (350 psi), static 53.48 ft.lbf (420 psi).

Friction: Hill's sampled predictive algorithm, friction sample interval
h_f = 5 ms [paper: JMFT = [J_M, FRC, 0.005]].  At each friction sample, with
the applied torque T_a = V P/12 - T_R:

* stuck and |T_a| <= STC: friction cancels T_a, the shaft stays at rest;
* stuck and |T_a| >  STC: break away, friction sign(T_a) FRC;
* moving: predict the rate at the end of the interval with friction
  sign(w) FRC (the prediction uses the exact solution of the coupled
  pressure/shaft equations, not just the inertia); if the rate would change
  sign, apply instead the constant friction that brings it exactly to zero at
  the end of the interval (bounded by STC) and stick there.

One refinement over a purely sampled block: while stuck, the pressure follows
an analytic exponential, so the instant at which |T_a| reaches STC is located
exactly inside the interval and the shaft breaks away there rather than at
the next sample.  Between events everything is advanced with the exact
discretization of the linear equations (inputs held over the step).
"""
import math

import numpy as np

from lti import DiscretizationCache, discretize

STICK, SLIDE, STOPPING = range(3)

AZIMUTH = {
    "displacement": 1.528,
    "compressibility": 0.00314,
    "leakage": 0.00314 * 0.60,
    "inertia": 1.00,
    "coulomb_friction": 44.57,
    "static_friction": 53.48,
    "friction_interval": 0.005,
    "gear_ratio": 28730.0,
    "bias_torque": 0.0,
}
ELEVATION = dict(AZIMUTH, inertia=0.664)
PSI_TORQUE = AZIMUTH["displacement"] / 12.0        # ft.lbf at the motor shaft per psi
# The DSS-14 antenna of Fig. 10: azimuth with the 150 psi bias torque [paper, Sec. IV].
DSS14 = dict(AZIMUTH, bias_torque=150.0 * PSI_TORQUE)
#: {table: {parameter: "[derived: how]"}} (see amplifier_circuit.DERIVED)
DERIVED = {"DSS14": {"bias_torque": f"[derived: the paper's 150 psi x V/12 = "
                                    f"{150.0 * PSI_TORQUE:.2f} ft.lbf at the motor shaft]"}}


class Motor:
    """State x = [P, w]; inputs u = [Q, T_R, T_f]."""

    def __init__(self, displacement, compressibility, leakage, inertia, coulomb_friction,
                 static_friction, friction_interval, gear_ratio, bias_torque=0.0):
        if static_friction < coulomb_friction:
            raise ValueError(f"parameter 'static_friction' = {static_friction} is below "
                             f"'coulomb_friction' = {coulomb_friction}")
        v, c, d, j = displacement, compressibility, leakage, inertia
        self.v12 = v / 12.0
        self.lam = d / c
        self.d = d
        self.frc = coulomb_friction
        self.stc = static_friction
        self.gear_ratio = gear_ratio
        self.bias = bias_torque      # acts like load torque: added to T_R wherever T_R enters
        self.interval_ns = round(friction_interval * 1e9)
        if self.interval_ns <= 0:
            raise ValueError(f"parameter 'friction_interval' = {friction_interval} is below 1 ns")
        b = np.array([[1.0 / c, 0.0, 0.0], [0.0, -1.0 / j, -1.0 / j]])
        self.moving = DiscretizationCache(np.array([[-d / c, -v / c], [v / (12.0 * j), 0.0]]), b)
        self.sticking = DiscretizationCache(np.array([[-d / c, 0.0], [0.0, 0.0]]),
                                            np.array([[1.0 / c, 0.0, 0.0], [0.0, 0.0, 0.0]]))
        self._coefficients = ({}, {})   # sticking, moving: duration [ns] -> floats
        self.p = 0.0                 # differential pressure [psi]
        self.w = 0.0                 # motor shaft rate [rad/s]
        self.stuck = True
        self.mode = STICK
        self.friction = 0.0          # held friction torque while sliding/stopping
        self.stop_at = None          # tick at which a STOPPING interval ends
        self.tick = 0

    def _coef(self, cache, duration_ns):
        """Discretization over duration_ns as plain floats (a 2x2 system is faster unrolled)."""
        table = self._coefficients[cache is self.moving]
        coef = table.get(duration_ns)
        if coef is None:
            ad, bd = cache.get(duration_ns * 1e-9)
            coef = (*ad.ravel().tolist(), *bd.ravel().tolist())
            if len(table) > 16:
                table.clear()
            table[duration_ns] = coef
        return coef

    # ------------------------------------------------------------ friction
    @property
    def x(self):
        return np.array([self.p, self.w])

    def applied_torque(self, load_torque):
        return self.v12 * self.p - load_torque

    def _sample(self, flow, load_torque):
        """Friction decision at a friction sample instant."""
        t_a = self.applied_torque(load_torque)
        self.stop_at = None
        if self.stuck or self.w == 0.0:
            if abs(t_a) > self.stc:
                self._break_away(t_a)
            else:
                self.stuck, self.mode = True, STICK
            return
        w = self.w
        t_f = math.copysign(self.frc, w)
        _, _, a10, a11, _, _, _, b10, b11, b12 = self._coef(self.moving, self.interval_ns)
        w_free = a10 * self.p + a11 * w + b10 * flow + b11 * load_torque   # end rate, no friction
        gain = b12                                     # d(end rate)/d(T_f) < 0
        w_pred = w_free + gain * t_f
        if w_pred == 0.0 or (w_pred > 0) == (w > 0):
            self.mode, self.friction = SLIDE, t_f
            return
        t_stop = -w_free / gain
        if abs(t_stop) <= self.stc:
            self.mode, self.friction = STOPPING, t_stop
            self.stop_at = self.tick + self.interval_ns
        else:   # even static friction cannot hold it: it reverses through zero
            self.mode, self.friction = SLIDE, math.copysign(self.stc, t_stop)

    def _break_away(self, t_a):
        self.stuck = False
        self.mode, self.friction = SLIDE, math.copysign(self.frc, t_a)

    def _time_to_break_away(self, flow, load_torque, duration):
        """Time within `duration` at which a stuck shaft's |T_a| reaches STC, or None."""
        p0 = self.p
        if self.lam == 0.0:
            return None
        p_inf = flow / self.d
        best = None
        for sign in (1.0, -1.0):
            p_edge = (sign * self.stc + load_torque) / self.v12
            # heading out through the edge (a state exactly on it breaks away at once)
            if (p_inf - p_edge) * sign > 0 and (p0 - p_edge) * sign <= 0:
                t = math.log((p0 - p_inf) / (p_edge - p_inf)) / self.lam
                if 0.0 <= t < duration and (best is None or t < best):
                    best = t
        return best

    # ------------------------------------------------------------ stepping
    def _advance(self, cache, duration_ns, flow, load_torque, friction, full_step):
        if full_step:
            a00, a01, a10, a11, b00, b01, b02, b10, b11, b12 = self._coef(cache, duration_ns)
        else:       # event-split pieces have arbitrary lengths: not worth caching
            ad, bd = discretize(cache.a, cache.b, duration_ns * 1e-9)
            # as floats: numpy scalars would make every later step's arithmetic slower
            a00, a01, a10, a11, b00, b01, b02, b10, b11, b12 = (*ad.ravel().tolist(),
                                                                *bd.ravel().tolist())
        p, w = self.p, self.w
        self.p = a00 * p + a01 * w + b00 * flow + b01 * load_torque + b02 * friction
        self.w = a10 * p + a11 * w + b10 * flow + b11 * load_torque + b12 * friction

    def step(self, flow, load_torque, h):
        """Advance by h [s] with the flow [in^3/s] and load torque [ft.lbf] held."""
        load_torque += self.bias
        end = self.tick + round(h * 1e9)
        hf = self.interval_ns
        sticking, moving = self._coefficients
        while self.tick < end:
            tick = self.tick
            if tick % hf == 0:
                self._sample(flow, load_torque)
            seg_end = (tick // hf + 1) * hf
            if seg_end > end:
                seg_end = end
            seg_ns = seg_end - tick
            # grid segments: a few distinct lengths, all cached
            if self.mode == STICK:
                t_b = self._time_to_break_away(flow, load_torque, seg_ns * 1e-9)
                if t_b is None:
                    coef, friction = sticking.get(seg_ns), 0.0
                    if coef is None:
                        coef = self._coef(self.sticking, seg_ns)
                else:
                    t_b_ns = t_b * 1e9
                    if t_b_ns > 0:
                        self._advance(self.sticking, t_b_ns, flow, load_torque, 0.0, False)
                    self._break_away(self.applied_torque(load_torque))
                    self._advance(self.moving, seg_ns - t_b_ns, flow, load_torque,
                                  self.friction, False)
                    coef = None
            else:
                coef, friction = moving.get(seg_ns), self.friction
                if coef is None:
                    coef = self._coef(self.moving, seg_ns)
            if coef is not None:        # _advance of a whole grid segment, inlined
                a00, a01, a10, a11, b00, b01, b02, b10, b11, b12 = coef
                p, w = self.p, self.w
                self.p = a00 * p + a01 * w + b00 * flow + b01 * load_torque + b02 * friction
                self.w = a10 * p + a11 * w + b10 * flow + b11 * load_torque + b12 * friction
            self.tick = seg_end
            if self.stop_at is not None and seg_end >= self.stop_at:
                self.w = 0.0
                self.stuck, self.mode, self.stop_at = True, STICK, None

    # ------------------------------------------------------------ outputs
    @property
    def pressure(self):
        return self.p

    @property
    def rate(self):
        return self.w

    def friction_torque(self, load_torque):
        """Friction torque acting now [ft.lbf] (while stuck: what holds the shaft);
        load_torque is T_R, without the bias."""
        if self.mode == STICK:
            return self.applied_torque(load_torque + self.bias)
        return self.friction

    def get_state(self):
        return {"x": [self.p, self.w], "stuck": self.stuck, "mode": self.mode,
                "friction": self.friction, "stop_at": self.stop_at, "tick": self.tick}

    def set_state(self, s):
        self.p, self.w = s["x"]
        self.stuck, self.mode = s["stuck"], s["mode"]
        self.friction, self.stop_at, self.tick = s["friction"], s["stop_at"], s["tick"]
