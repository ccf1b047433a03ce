"""Flexible antenna structure with gearbox, pedestal/alidade and encoder (Hill 1988, Figs. 7-8, Table 1).

States x (17): theta_G, theta_B, w_B, theta_1..5, w_1..5, theta_P1..2, w_P1..2.

  theta_G' = omega_m / N                     gearbox output angle, relative to the base
  T_G      = K_G (theta_G - theta_E)         gearbox torque; theta_E = theta_B - theta_base
  J_B w_B' = T_G - B w_B - sum_i [K_i (theta_B - theta_i) + c_i (w_B - w_i)] + T_d - T_fa
  J_i w_i' = K_i (theta_B - theta_i) + c_i (w_B - w_i),   J_i = K_i / omega_i^2,  c_i = 2 zeta omega_i J_i
  J_Pj w_Pj' = -K_Pj theta_Pj - c_Pj w_Pj - T_G,   K_Pj = J_Pj omega_Pj^2,  c_Pj = 2 zeta_P omega_Pj J_Pj,
                                             theta_base = sum_j theta_Pj

Outputs: theta_B (inertial), theta_E = theta_B - theta_base (what the encoder
sees, relative to the base), theta_IRA = a0 theta_B + sum a_i theta_i with
a0 = 1 - sum a_i (inertial), T_R = T_G / N (reaction torque at the motor
shaft), encoder rate w_B - w_base, and encoder counts round(theta_E / q),
q = 2 pi / 2^20.

[paper]: K_G, J_B, B, the modal K_i, omega_i^2, a_i, and the base inertias
and squared frequencies (pedestal for AZ, alidade for EL).
[assumed]: the coupling form of the base -- two modes in parallel, driven by
the reaction of the gearbox torque, their angles summing to the base angle
("the same form" as the flexible modes, Hill's eq. 7), with the motor and
gearbox housing riding on the base -- and the damping ratios zeta of the
flexible modes and zeta_P of the base modes, both 0 by default (the paper's
model has none; with zeta_P = 0 the base modes at 178 and 205 rad/s decay
only through the axis damping, at about 0.001 1/s).

Axis-side Coulomb friction T_fa (Fig. 7 has "axis damping and Coulomb
friction"; the report lumps all friction at the motor shaft because "the actual
distribution between motor shaft and antenna axis is unknown"): level F =
axis_coulomb_friction [ft.lbf at the axis], 0 by default (off, the paper's
model).  When F > 0 it is Hill's predictive rule applied to the bull gear at
each step: the end-of-step bull-gear rate is predicted from the exact
discretization; a moving bull gear gets sign(w_B) F unless that would reverse
it, in which case (and while at rest) the torque that brings w_B exactly to 0
at the end of the step is applied when it is within F, else F against the
motion.  One level for sticking and sliding.  Splitting a fraction f of the
motor's friction across the gearbox: motor friction x (1 - f), and
F = f x 44.57 ft.lbf x N at the axis.
"""
import math

import numpy as np

from lti import DiscretizationCache

N_MODES = 5
N_BASE = 2
N_STATES = 3 + 2 * N_MODES + 2 * N_BASE

AZIMUTH = {
    "gear_ratio": 28730.0,
    "gear_stiffness": 2.1654e11,
    "bullgear_inertia": 1.4965e8,
    "axis_damping": 2.13e8,
    "mode_stiffness": [2.238e9, 4.516e9, 3.651e9, 1.233e9, 0.564e9],
    "mode_frequency_squared": [63.47, 69.09, 97.81, 189.0, 285.68],
    "ira_coefficient": [0.1331, 0.2767, 0.1169, 0.0099, 0.0376],
    "modal_damping": 0.0,
    "base_damping": 0.0,
    "base_inertia": [2.105e8, 1.74e8],
    "base_frequency_squared": [3.0936e4, 4.063e4],
    "counts_per_rev": float(2 ** 20),
    "axis_coulomb_friction": 0.0,
}
ELEVATION = dict(
    AZIMUTH,
    gear_stiffness=3.0759e11,
    bullgear_inertia=8.7989e7,
    mode_stiffness=[22.61e9, 6.564e9, 1.566e9, 3.406e9, 0.699e9],
    mode_frequency_squared=[218.77, 313.04, 411.12, 476.72, 656.85],
    ira_coefficient=[0.2939, 0.0977, 0.0266, 0.0309, 0.0050],
    base_inertia=[1.197e7, 1.098e8],
    base_frequency_squared=[4600.0, 1026.0],
)

_WB = 2                      # state index of the bull-gear rate w_B

# Output rows of the output matrix.
BULLGEAR, ENCODER, IRA, REACTION, ENCODER_RATE = range(5)


def state_space(gear_ratio, gear_stiffness, bullgear_inertia, axis_damping, mode_stiffness,
                mode_frequency_squared, ira_coefficient, modal_damping, base_damping, base_inertia,
                base_frequency_squared, counts_per_rev=None, axis_coulomb_friction=0.0):
    """Continuous (A, B, C): inputs [omega_m, T_d], outputs in the order of the constants above.
    (Axis friction is a nonlinear torque on the T_d input: not part of the matrices.)"""
    a = np.zeros((N_STATES, N_STATES))
    b = np.zeros((N_STATES, 2))
    g, tb, wb = 0, 1, 2
    th = lambda i: 3 + i                     # noqa: E731  modal angle
    wm = lambda i: 3 + N_MODES + i           # noqa: E731  modal rate
    tp = lambda j: 3 + 2 * N_MODES + j       # noqa: E731  base angle
    wp = lambda j: 3 + 2 * N_MODES + N_BASE + j  # noqa: E731  base rate
    kg, jb = gear_stiffness, bullgear_inertia

    tg = np.zeros(N_STATES)                  # T_G as a row over the states
    tg[g], tg[tb] = kg, -kg
    for j in range(N_BASE):
        tg[tp(j)] = kg

    b[g, 0] = 1.0 / gear_ratio
    a[tb, wb] = 1.0
    a[wb] += tg / jb
    a[wb, wb] -= axis_damping / jb
    b[wb, 1] = 1.0 / jb
    for i in range(N_MODES):
        k, w2 = mode_stiffness[i], mode_frequency_squared[i]
        ji = k / w2
        ci = 2.0 * modal_damping * math.sqrt(w2) * ji
        a[th(i), wm(i)] = 1.0
        a[wb, tb] -= k / jb
        a[wb, th(i)] += k / jb
        a[wb, wb] -= ci / jb
        a[wb, wm(i)] += ci / jb
        a[wm(i), tb] += k / ji
        a[wm(i), th(i)] -= k / ji
        a[wm(i), wb] += ci / ji
        a[wm(i), wm(i)] -= ci / ji
    for j in range(N_BASE):
        jp, w2 = base_inertia[j], base_frequency_squared[j]
        a[tp(j), wp(j)] = 1.0
        a[wp(j)] -= tg / jp
        a[wp(j), tp(j)] -= w2
        a[wp(j), wp(j)] -= 2.0 * base_damping * math.sqrt(w2)

    c = np.zeros((5, N_STATES))
    c[BULLGEAR, tb] = 1.0
    c[ENCODER, tb] = 1.0
    c[ENCODER_RATE, wb] = 1.0
    for j in range(N_BASE):
        c[ENCODER, tp(j)] = -1.0
        c[ENCODER_RATE, wp(j)] = -1.0
    c[IRA, tb] = 1.0 - sum(ira_coefficient)
    for i in range(N_MODES):
        c[IRA, th(i)] = ira_coefficient[i]
    c[REACTION] = tg / gear_ratio
    return a, b, c


class Structure:
    def __init__(self, **params):
        for name in ("mode_stiffness", "mode_frequency_squared", "ira_coefficient"):
            if len(params[name]) != N_MODES:
                raise ValueError(f"parameter '{name}' needs {N_MODES} values")
        for name in ("base_inertia", "base_frequency_squared"):
            if len(params[name]) != N_BASE:
                raise ValueError(f"parameter '{name}' needs {N_BASE} values")
        a, b, c = state_space(**params)
        self.axis_friction = params.get("axis_coulomb_friction", 0.0)
        if self.axis_friction < 0:
            raise ValueError(f"parameter 'axis_coulomb_friction' = {self.axis_friction} is negative")
        self.cache = DiscretizationCache(a, b)
        self.c = c
        self.count_angle = 2.0 * math.pi / params["counts_per_rev"]
        # Two buffers v = [x; u; y], used in turn: one matrix G per step length maps [x; u] of
        # one buffer to [x+; 0; y+] in the other (G = [[Ad, Bd], [0, 0], [C Ad, C Bd]]), so a
        # step is a single matrix-vector product and no copy.
        size = N_STATES + 2 + 5
        self._bufs = (np.zeros(size), np.zeros(size))
        self._heads = tuple(v[:N_STATES + 2] for v in self._bufs)   # [x; u] views
        self._ys = tuple(v[N_STATES + 2:] for v in self._bufs)      # y views
        self._cur = 0
        self._h = None
        self._g = None
        self._g_by_h = {}      # a few step lengths (a master with a variable step reuses them)

    @property
    def x(self):
        """The state (a view of the current buffer)."""
        return self._bufs[self._cur][:N_STATES]

    @property
    def y(self):
        """The outputs of the current state (a view of the current buffer)."""
        return self._ys[self._cur]

    def _step_matrix(self, h):
        ad, bd = self.cache.get(h)
        top = np.hstack([ad, bd])
        return np.ascontiguousarray(np.vstack([top, np.zeros((2, N_STATES + 2)), self.c @ top]))

    def step(self, motor_rate, disturbance_torque, h):
        if h != self._h:
            g = self._g_by_h.get(h)
            if g is None:
                if len(self._g_by_h) >= 8:
                    self._g_by_h.clear()
                g = self._g_by_h[h] = self._step_matrix(h)
            self._g, self._h = g, h
        cur = self._cur
        v = self._bufs[cur]
        v[N_STATES] = motor_rate
        v[N_STATES + 1] = disturbance_torque
        if self.axis_friction:
            self._axis_friction_step()
            return
        np.dot(self._g, self._heads[cur], out=self._bufs[1 - cur])
        self._cur = 1 - cur

    def _axis_friction_step(self):
        """One step with the axis-side Coulomb friction decided by prediction (see module doc)."""
        cur = self._cur
        xu, g, f = self._heads[cur], self._g, self.axis_friction
        row = g[_WB]
        w = xu[_WB]
        w_free = float(row @ xu)                  # end-of-step bull-gear rate without friction
        gain = row[N_STATES + 1]                  # d(end rate)/d(T_d) > 0; friction enters as -T_fa
        stop = False
        if w != 0.0 and (w_free - gain * math.copysign(f, w)) * w > 0:
            t_f = math.copysign(f, w)             # slides on
        else:
            t_f = w_free / gain                   # the torque that ends the step at rest
            stop = abs(t_f) <= f
            if not stop:
                t_f = math.copysign(f, t_f)       # breaks away / goes through zero against F
        xu[N_STATES + 1] -= t_f
        np.dot(g, xu, out=self._bufs[1 - cur])
        self._cur = 1 - cur
        if stop:
            self.x[_WB] = 0.0
            self.refresh_outputs()

    def outputs(self):
        """Outputs of the current state (after a step they are already up to date)."""
        return self.y

    def output_values(self):
        """The outputs as a list of floats (in the order of the constants above)."""
        return self._ys[self._cur].tolist()

    def encoder_counts(self, angle=None):
        """Encoder reading [counts] of the encoder angle [rad] (default: the current one)."""
        if angle is None:
            angle = float(self.y[ENCODER])
        return float(math.floor(angle / self.count_angle + 0.5))

    def refresh_outputs(self):
        self.y[:] = self.c @ self.x

    def get_state(self):
        return {"x": self.x.tolist()}

    def set_state(self, s):
        self.x[:] = s["x"]
        self.refresh_outputs()
