"""Digital position-loop controller of the 70-m antenna axis (Hill 1988, eqs. 1-5).

Sampled every T = 50 ms.  At a sample instant n the controller reads the
encoder Y(n) and the command R(n) and computes the rate command U(n) at the
same instant (the real controller minimizes its computation delay), which is
then held until the next sample.

Two forms:

* ``PID`` -- the proportional-integral-derivative linear feedback equivalent
  that Hill used for the limit-cycle run (derivative on the measurement, so a
  command step gives no derivative kick; conditional-integration anti-windup
  at the rate limit).
* ``STATE_SPACE`` -- the estimator/state-feedback law of eqs. (4)-(5) written
  as one discrete state-space block with inputs w = [Y(n), R(n-1), R(n)] and
  outputs [U(n), E2(n)]:
        x(n) = A x(n-1) + B w(n),   [U; E2](n) = C x(n-1) + D w(n)
  with A = [I-LH][Phi-Gamma K], C = -K A, D = -K B + [0 0 N] (the paper's
  order of the inputs is Y, R(n-1), R(n)).  The paper's form assumes the
  computed U is applied; when the rate limit clamps it, the estimator would
  wind up.  Two optional gains feed the clamp's effect d(n) = U_applied(n) -
  U(n) back, as the estimator sees it:
        x(n) += G d(n-1),   [U; E2](n) += F d(n-1)
  with G = [I-LH] Gamma and F = [-K G; H G] (zero: the paper's form).

Units inside the law: angles in deg, rate command in deg/s.  The interface
converts encoder counts (2^20 per revolution) and the command in rad.
"""
import math

import numpy as np

PID = 0
STATE_SPACE = 1
STATES = 6  # dimension of the estimator state E1..E6 in the paper

COUNTS_PER_REV = 2 ** 20


def pid_state_space(kp, ki, kd, period):
    """(A, B, C, D) of the unsaturated PID law in the state-space form above.

    States: x1 = integral term [deg/s], x2 = previous encoder angle [deg].
    Output 2 (E2) is the measured angle itself.  With these matrices the
    STATE_SPACE mode reproduces the PID mode exactly while the rate command
    stays inside the rate limit.
    """
    a = np.zeros((STATES, STATES))
    b = np.zeros((STATES, 3))
    c = np.zeros((2, STATES))
    d = np.zeros((2, 3))
    a[0, 0] = 1.0
    b[0, :] = [-ki * period, 0.0, ki * period]
    b[1, :] = [1.0, 0.0, 0.0]
    c[0, :2] = [1.0, kd / period]
    d[0, :] = [-kp - kd / period, 0.0, kp]
    d[1, :] = [1.0, 0.0, 0.0]
    return a, b, c, d


class PositionController:
    """The control law, free of FMI: output() is pure, commit() advances one sample."""

    def __init__(self, mode, period, kp, ki, kd, rate_limit, a, b, c, d,
                 counts_per_rev=COUNTS_PER_REV, g=None, f=None):
        if mode not in (PID, STATE_SPACE):
            raise ValueError(f"parameter 'mode' = {mode} must be 0 (PID) or 1 (state space)")
        self.mode = mode
        self.period = period
        self.kp, self.ki, self.kd = kp, ki, kd
        self.rate_limit = rate_limit
        self.a = np.array(a, dtype=float).reshape(STATES, STATES)
        self.b = np.array(b, dtype=float).reshape(STATES, 3)
        self.c = np.array(c, dtype=float).reshape(2, STATES)
        self.d = np.array(d, dtype=float).reshape(2, 3)
        self.g = np.zeros(STATES) if g is None else np.array(g, dtype=float).reshape(STATES)
        self.f = np.zeros(2) if f is None else np.array(f, dtype=float).reshape(2)
        for name, m in (("A", self.a), ("B", self.b), ("C", self.c), ("D", self.d),
                        ("G", self.g), ("F", self.f)):
            if not np.all(np.isfinite(m)):
                raise ValueError(f"state-space matrix {name} has a non-finite entry")
        self.deg_per_count = 360.0 / counts_per_rev
        self.reset()

    def reset(self):
        self.integral = 0.0      # PID integral term [deg/s]
        self.y_prev = None       # previous encoder angle [deg]
        self.x = np.zeros(STATES)
        self.r_prev = 0.0        # R(n-1) [deg]
        self.clamp_prev = 0.0    # d(n-1) = U_applied - U [deg/s]
        self._w = np.zeros(3)

    def _clamp(self, u):
        lim = self.rate_limit
        return lim if u > lim else (-lim if u < -lim else u)

    def output(self, counts, command_rad):
        """(U [deg/s], E2 [deg]) at a sample instant, from this instant's inputs."""
        y = counts * self.deg_per_count
        r = math.degrees(command_rad)
        if self.mode == PID:
            y_prev = y if self.y_prev is None else self.y_prev
            u = self.kp * (r - y) + self.integral - self.kd * (y - y_prev) / self.period
            return self._clamp(u), y
        u, e2 = self._law(y, r)
        return self._clamp(u), e2

    def _law(self, y, r):
        """Unclamped (U, E2) of the state-space form at this sample."""
        w = self._w
        w[0], w[1], w[2] = y, self.r_prev, r
        out = self.c @ self.x + self.d @ w
        return out[0] + self.f[0] * self.clamp_prev, out[1] + self.f[1] * self.clamp_prev

    def commit(self, counts, command_rad):
        """Take the sample: return (U, E2) and advance the law's state."""
        u, e2 = self.output(counts, command_rad)
        y = counts * self.deg_per_count
        r = math.degrees(command_rad)
        if self.mode == PID:
            e = r - y
            unsat = self.kp * e + self.integral - self.kd * (
                0.0 if self.y_prev is None else (y - self.y_prev)) / self.period
            saturated = abs(unsat) > self.rate_limit and e * unsat > 0
            if not saturated:
                self.integral += self.ki * self.period * e
            self.y_prev = y
        else:
            u_law, _ = self._law(y, r)
            self.x = self.a @ self.x + self.b @ self._w + self.g * self.clamp_prev
            self.clamp_prev = u - u_law
        self.r_prev = r
        return u, e2

    def get_state(self):
        return {"integral": self.integral, "y_prev": self.y_prev,
                "x": self.x.tolist(), "r_prev": self.r_prev, "clamp_prev": self.clamp_prev}

    def set_state(self, s):
        self.integral = s["integral"]
        self.y_prev = s["y_prev"]
        self.x = np.array(s["x"], dtype=float)
        self.r_prev = s["r_prev"]
        self.clamp_prev = s["clamp_prev"]
