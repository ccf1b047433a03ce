"""Eigenvalues of the rate loop from the coupled FMUs themselves.

Method: the four rate-loop FMUs (amplifier, valve, motor, structure; rate
command 0, friction 0) are coupled by the Gauss-Seidel communication step of
cosim_loop at step h.  Their serialized FMU states give the co-simulation's
state vector X (amplifier z[5], valve roll-off output, motor [P, w],
structure x[17]).  Each column of the one-step map Phi_h = dX(t+h)/dX(t) is
obtained by setting a perturbed state with setFMUstate, taking one coupled
step and reading the states back (central difference; the map is linear, so
this is exact up to round-off).  The co-simulation's eigenvalues are
lambda_k(h) = log(mu_k(Phi_h)) / h; they differ from the continuous ones by
the zero-order-hold coupling error, which is a power series in h.
Richardson extrapolation over h, h/2, h/4, ... removes it.

Linearization conditions set in the FMU states: motor sliding with zero
friction, the step taken between friction samples (t = 1 ms), the limiter in
its linear regime (perturbations far below its 7.5 mV slewing threshold).

A second, well-conditioned route to the same continuous system (`continuous_system`): each
block advances its linear part with the exact zero-order-hold discretization, so one block's
one-step map with its inputs held, [[Phi_i, Gamma_i], [0, I]], is exactly
exp([[A_i, B_i], [0, 0]] h) and its log gives (A_i, B_i) with no step-size error at all; the
outputs read at a set state give C_i (the continuous blocks do not feed through).  Closing the
rate loop's connections on these gives the coupled FMUs' continuous (A, B) to round-off: no
Richardson extrapolation, whose amplified round-off made the zeros depend on the CPU's SIMD
kernels (3.3e-2 1/s on one CPU, 3.4e-3 on another).
"""
import copy

import numpy as np
from scipy.linalg import logm

from . import cases, physics
from .cosim_loop import Block, case_parameters
from .linear_model import sort_eigenvalues

RATE_LOOP = ("amplifier", "valve", "motor", "structure")
T0_NS = 1_000_000          # linearize at t = 1 ms: between two 5 ms friction samples
# Each block's slice of X, its inputs and its output, and the rate loop's connections
# (input -> the block whose output feeds it); the inputs not listed are the loop's own:
# the rate command V_RC [V] (input 0 of B) and the disturbance torque (held at 0).
SLICES = {"amplifier": slice(0, 5), "valve": slice(5, 6), "motor": slice(6, 8)}
INPUTS = {"amplifier": "a_in", "valve": "v_in", "motor": "m_in", "structure": "s_in"}
OUTPUTS = {"amplifier": "a_out", "valve": "v_out", "motor": "m_out", "structure": "s_out"}
CONNECTIONS = {("amplifier", 1): "motor", ("valve", 0): "amplifier", ("motor", 0): "valve",
               ("motor", 1): "structure", ("structure", 0): "motor"}
LOOP_INPUT = ("amplifier", 0)


class RateLoopFmus:
    """The four rate-loop FMUs, with state access as one vector X (units of the blocks)."""

    def __init__(self, case=None, perturb_ulps=0, seed=0):
        """perturb_ulps: every state and output read from the FMUs is multiplied by
        (1 + k eps), k uniform in +-perturb_ulps (the tests' check that a verdict does not hang
        on the last bits of the FMUs' arithmetic)."""
        self.perturb_ulps = perturb_ulps
        self._rng = np.random.default_rng(seed)
        case = case or cases.limit_cycle_case(1.0, overrides=cases.NO_FRICTION)
        params = case_parameters(case)
        self.b = {k: Block(k, physics.BUILD_FMUS, f"lin_{k}") for k in RATE_LOOP}
        for k, blk in self.b.items():
            blk.initialize(params[k])
        self.template = {k: blk.get_state() for k, blk in self.b.items()}
        m = self.template["motor"]["model"]
        self.motor_sliding = {"stuck": False, "mode": 1, "friction": 0.0, "stop_at": None}
        if set(self.motor_sliding) - set(m):
            raise RuntimeError(f"motor FMU state has changed its fields: {sorted(m)}")
        self.n_struct = len(self.template["structure"]["model"]["x"])
        self.n = 5 + 1 + 2 + self.n_struct
        self.slices = dict(SLICES, structure=slice(8, self.n))
        v = {k: blk.vr for k, blk in self.b.items()}
        self.vr = {"a_in": [v["amplifier"]("rate_command_voltage"), v["amplifier"]("motor_rate")],
                   "a_out": [v["amplifier"]("valve_current")],
                   "v_in": [v["valve"]("valve_current")], "v_out": [v["valve"]("flow")],
                   "m_in": [v["motor"]("flow"), v["motor"]("load_torque")],
                   "m_out": [v["motor"]("motor_rate")],
                   "s_in": [v["structure"]("motor_rate"), v["structure"]("disturbance_torque")],
                   "s_out": [v["structure"]("reaction_torque")]}

    def close(self):
        for blk in self.b.values():
            blk.close()

    def set_x(self, x, t_ns=T0_NS):
        st = copy.deepcopy(self.template)
        for s in st.values():
            s["time"] = t_ns * 1e-9
            s.pop("outputs", None)         # edited states: outputs from the set model state
        st["amplifier"]["model"]["z"] = list(x[0:5])
        st["valve"]["model"].update(lagged=x[5], spool=x[5])
        st["motor"]["model"].update(self.motor_sliding, x=list(x[6:8]), tick=t_ns)
        st["structure"]["model"]["x"] = list(x[8:])
        for k, blk in self.b.items():
            blk.set_state(st[k])

    def _perturbed(self, values):
        values = np.asarray(values, dtype=float)
        if not self.perturb_ulps:
            return values
        k = self._rng.uniform(-self.perturb_ulps, self.perturb_ulps, values.shape)
        return values * (1.0 + k * np.finfo(float).eps)

    def get_x(self):
        st = {k: blk.get_state() for k, blk in self.b.items()}
        return self._perturbed(np.concatenate([
            st["amplifier"]["model"]["z"], [st["valve"]["model"]["lagged"]],
            st["motor"]["model"]["x"], st["structure"]["model"]["x"]]))

    def block_matrices(self, block, h=1e-3, delta=1e-6):
        """(A_i, B_i, C_i) of one block: log of its one-step map with held inputs over h [s]
        (exact for a ZOH-discretized linear block, whatever h, as long as |Im(lambda)| h < pi),
        C_i from the output at the set state.  Central differences of size delta in the
        block's own units; the other blocks' states stay 0."""
        blk, sl = self.b[block], self.slices[block]
        vr_in, vr_out = self.vr[INPUTS[block]], self.vr[OUTPUTS[block]]
        n, m = sl.stop - sl.start, len(vr_in)

        def response(z):
            x = np.zeros(self.n)
            x[sl] = z[:n]
            self.set_x(x)
            y = self._perturbed(blk.fmu.getReal(vr_out))
            blk.fmu.setReal(vr_in, list(z[n:]))
            blk.fmu.doStep(T0_NS * 1e-9, h)
            return self.get_x()[sl], y

        aug, c = np.eye(n + m), np.zeros((len(vr_out), n))
        for j in range(n + m):
            z = np.zeros(n + m)
            z[j] = delta
            (xp, yp), (xm, ym) = response(z), response(-z)
            aug[:n, j] = (xp - xm) / (2 * delta)
            if j < n:
                c[:, j] = (yp - ym) / (2 * delta)
        ab = np.real(logm(aug)) / h
        return ab[:n, :n], ab[:n, n:], c

    def continuous_system(self, h=1e-3, delta=1e-6):
        """(A, b) of the coupled rate loop, X' = A X + b V_RC, from the blocks' own exact maps
        closed by the loop's connections (module docstring)."""
        mats = {k: self.block_matrices(k, h, delta) for k in RATE_LOOP}
        a, b = np.zeros((self.n, self.n)), np.zeros(self.n)
        for k, (a_k, _, _) in mats.items():
            a[self.slices[k], self.slices[k]] = a_k
        for (k, j), source in CONNECTIONS.items():
            a[self.slices[k], self.slices[source]] += np.outer(mats[k][1][:, j], mats[source][2][0])
        k, j = LOOP_INPUT
        b[self.slices[k]] = mats[k][1][:, j]
        return a, b

    def step(self, h_ns, t_ns=T0_NS, v_rc=0.0, tach=None):
        """One Gauss-Seidel step of the rate loop (rate command v_rc [V]), as cosim_loop orders it.
        tach [rad/s]: the amplifier's motor-rate input instead of the motor's rate (the loop
        broken at the tachometer), None to close the loop."""
        a, v, m, s = (self.b[k].fmu for k in RATE_LOOP)
        t, h = t_ns * 1e-9, h_ns * 1e-9
        r = self.vr
        t_r = s.getReal(r["s_out"])[0]
        a.setReal(r["a_in"], [v_rc, m.getReal(r["m_out"])[0] if tach is None else tach])
        a.doStep(t, h)
        v.setReal(r["v_in"], a.getReal(r["a_out"]))
        v.doStep(t, h)
        m.setReal(r["m_in"], [v.getReal(r["v_out"])[0], t_r])
        m.doStep(t, h)
        s.setReal(r["s_in"], [m.getReal(r["m_out"])[0], 0.0])
        s.doStep(t, h)

    def step_map(self, h, scale=None):
        """Phi_h (n x n): the coupled FMUs' one-step map at communication step h [s]."""
        h_ns = round(h * 1e9)
        scale = np.full(self.n, 1e-6) if scale is None else scale
        phi = np.zeros((self.n, self.n))
        for j in range(self.n):
            cols = []
            for sign in (1.0, -1.0):
                x = np.zeros(self.n)
                x[j] = sign * scale[j]
                self.set_x(x)
                self.step(h_ns)
                cols.append(self.get_x())
            phi[:, j] = (cols[0] - cols[1]) / (2 * scale[j])
        return phi


    def input_map(self, h, delta=1e-6):
        """Gamma_h (n): the state after one coupled step from X = 0 per volt of rate command."""
        h_ns = round(h * 1e9)
        cols = []
        for sign in (1.0, -1.0):
            self.set_x(np.zeros(self.n))
            self.step(h_ns, v_rc=sign * delta)
            cols.append(self.get_x())
        return (cols[0] - cols[1]) / (2 * delta)


    def linear_maps(self, h, outputs, delta=1e-6):
        """The rate loop broken at the tachometer input of the amplifier, as the coupled FMUs
        give it at communication step h [s] (the map is linear, so one-sided differences from
        X = 0 are exact up to round-off):
            X(k+1) = Phi X(k) + g_rc V_RC(k) + g_tach u(k),   y = C X
        u [rad/s] the amplifier's motor-rate input, V_RC [V] the rate command, y the FMU outputs
        `outputs` [(block, variable)] read from the set states.  Closing the loop
        (u = motor rate = C_w X) gives Phi + g_tach C_w, as step() does.
        Returns (Phi, g_rc, g_tach, C)."""
        h_ns = round(h * 1e9)
        vrs = [(self.b[k].fmu, self.b[k].vr(v)) for k, v in outputs]

        def after(x, outputs=None, **inputs):
            self.set_x(x)
            if outputs is not None:         # the outputs of the state just set
                outputs[:] = [f.getReal([vr])[0] for f, vr in vrs]
            self.step(h_ns, **inputs)
            return self.get_x()
        zero = np.zeros(self.n)
        x0 = after(zero, tach=0.0)
        phi, c = np.zeros((self.n, self.n)), np.zeros((len(outputs), self.n))
        for j in range(self.n):
            x = zero.copy()
            x[j] = delta
            y = np.zeros(len(outputs))
            phi[:, j] = (after(x, y, tach=0.0) - x0) / delta
            c[:, j] = y / delta
        g_rc = (after(zero, tach=0.0, v_rc=delta) - x0) / delta
        g_tach = (after(zero, tach=delta) - x0) / delta
        return phi, g_rc, g_tach, c


def _match(ref, lam):
    """Reorder lam to pair each with the nearest entry of ref (greedy, nearest first)."""
    lam = list(lam)
    out = np.empty(len(ref), dtype=complex)
    order = np.argsort([min(abs(r - l) for l in lam) for r in ref])
    for i in order:
        k = int(np.argmin([abs(ref[i] - l) for l in lam]))
        out[i] = lam.pop(k)
    return out


def eigenvalues(h0=1e-4, levels=4, fmus=None):
    """Richardson-extrapolated eigenvalues [1/s] of the coupled FMUs' rate loop.

    Returns (lam, table): lam sorted like linear_model.eigenvalues; table[h] the raw
    co-simulation eigenvalues at step h (matched to lam's order)."""
    own = fmus is None
    fmus = fmus or RateLoopFmus()
    try:
        steps = [h0 / 2 ** k for k in range(levels)]
        raw = []
        for h in steps:
            mu = np.linalg.eigvals(fmus.step_map(h))
            raw.append(np.log(mu.astype(complex)) / h)
    finally:
        if own:
            fmus.close()
    base = sort_eigenvalues(raw[-1])
    raw = [_match(base, r) for r in raw]
    # Richardson tableau for an error series in h, h^2, ... (step ratio 2)
    t = [np.array(r) for r in raw]
    for p in range(1, levels):
        t = [(2 ** p * t[i + 1] - t[i]) / (2 ** p - 1) for i in range(len(t) - 1)]
    lam = t[0]
    # the rigid-body (position) mode is exactly 0 in the continuous model and log(1) = 0 here
    return lam, dict(zip(steps, raw))


def tolerance_ratios(a, b, abs_tol=1e-3, rel_tol=1e-3, knee=100.0):
    """Per eigenvalue of a, the larger of its real and imaginary parts' differences from the
    matched one of b, as a fraction of the cross-check's tolerance: abs_tol [1/s] where
    |lambda| < knee [1/s], rel_tol * |lambda| above.  Below 1 agrees; how far below is the
    verdict's margin."""
    a, b = np.asarray(a), _match(np.asarray(a), b)
    tol = np.where(np.abs(a) < knee, abs_tol, rel_tol * np.abs(a))
    return np.maximum(np.abs(a.real - b.real), np.abs(a.imag - b.imag)) / tol


def agree(a, b, abs_tol=1e-3, rel_tol=1e-3, knee=100.0):
    """The cross-check's "three decimal places" (tolerance_ratios <= 1), a boolean array over
    the (matched) pairs."""
    return tolerance_ratios(a, b, abs_tol, rel_tol, knee) <= 1.0
