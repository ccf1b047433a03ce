"""Monolithic reference model: the six blocks as one state vector and one integrator.

State X (25), in the blocks' own units:
    X[0:5]   amplifier  [V_RL, V_AT, xc1, xc2, i]        (V, V, -, -, mA)
    X[5]     valve roll-off output                        (mA)
    X[6:8]   motor      [P, w]                            (psi, rad/s)
    X[8:25]  structure  (structure_dynamics state order)  (rad, rad/s)

The continuous part is assembled from the blocks' own matrices (amplifier
regime matrices, valve lag, motor moving/sticking matrices, structure
state_space) with every inter-block connection written into one matrix, so
the coupling is exact.  It is advanced with its exact discretization over a
fine fixed step `h` (0.1 ms by default); inputs constant over a piece:
    u = [V_RC, 1, T_f, T_d, i_clamp - i, q_eff - q_lag]
(V, -, ft.lbf, ft.lbf, mA, mA).  The last two are the residuals of the
valve-current clamp and of the valve hysteresis/deadband: zero while those
nonlinearities are inactive, otherwise held over one fine step (the only
approximation, O(h)).

The discrete logic is the blocks' own code, called on the monolithic state:
the amplifier's limiter regime and its exact regime-change instants
(`Amplifier._regime/_segment`) split a fine step; Hill's friction decision
(`Motor._sample`) runs every friction interval with the flow and load torque
of that instant; while stuck, break-away is located inside a fine step by
root finding on the coupled solution; the 50 ms controller, the DAC and the
encoder quantizer are the physics objects themselves.

How it differs from the co-simulation: only in the coupling.  The
co-simulation holds each block's inputs constant over a communication step
(zero-order hold, Gauss-Seidel order); here no signal between blocks is
held, except the two residuals above.
"""
import math
import sys

import numpy as np
from scipy.optimize import brentq

from . import physics

AMP = slice(0, 5)
VALVE = 5
P, W = 6, 7
STRUCT = slice(8, 25)
N_X = 25
N_U = 6
V_RC, ONE, T_F, T_D, I_RES, Q_RES = range(N_U)

RECORDED = ("time", "position_command", "rate_command", "rate_command_voltage", "valve_current",
            "flow", "pressure", "motor_rate", "axis_rate", "encoder_angle", "encoder_counts",
            "stuck")
"""Recorded signals (rad, deg/s, V, mA, in^3/s, psi, rad/s, deg/s, rad, count, 0/1)."""


def _lti():
    physics.module("amplifier_circuit")      # puts fmus/common on sys.path
    import lti  # noqa: E402  the blocks' own exact ZOH discretization
    return lti


class ReferenceModel:
    def __init__(self, case, h=1e-4):
        """case: a cases.Case; h: fine step [s], must divide the friction interval."""
        self.case = case
        self.h_ns = round(h * 1e9)
        amp_mod = physics.module("amplifier_circuit")
        motor_mod = physics.module("motor_dynamics")
        struct_mod = physics.module("structure_dynamics")
        self._stick_mode = motor_mod.STICK
        self._stopping_mode = motor_mod.STOPPING

        self.amp = amp_mod.Amplifier(**case.block_parameters("amplifier"))
        vp = case.block_parameters("valve")
        self.valve = physics.module("valve_flow").Valve(**vp)
        mp = case.block_parameters("motor")
        self.motor = motor_mod.Motor(**mp)
        sp = case.block_parameters("structure")
        if sp.get("axis_coulomb_friction", 0.0):
            raise ValueError("reference model: structure.axis_coulomb_friction must be 0 "
                             "(axis-side friction is modelled in the structure FMU only)")
        self.structure = struct_mod.Structure(**sp)
        a_s, b_s, c_s = struct_mod.state_space(**sp)
        self.c_s = c_s
        self.i_reaction = struct_mod.REACTION
        self.i_encoder = struct_mod.ENCODER

        c = case.controller
        cl = physics.module("controller_law")
        self.law = cl.PositionController(c["mode"], c["sample_period"], c["kp"], c["ki"],
                                         c["kd"], c["rate_limit"], c["a"], c["b"], c["c"],
                                         c["d"], c["counts_per_rev"])
        self.dac = physics.module("dac_quantizer").Dac(case.dac["scale"], case.dac["bits"],
                                                       case.dac["full_scale"])
        self.period_ns = round(c["sample_period"] * 1e9)
        self.friction_ns = round(mp["friction_interval"] * 1e9)
        if self.friction_ns % self.h_ns or self.period_ns % self.h_ns:
            raise ValueError(f"fine step {h} s must divide the friction interval and sample period")
        self.flow_gain = vp["flow_gain"]
        self.nonlinear_valve = vp["hysteresis"] > 0 or vp["deadband"] > 0
        self.current_limit = case.block_parameters("amplifier")["current_limit"]
        self.static_friction = mp["static_friction"]
        self.bias = mp.get("bias_torque", 0.0)     # enters like T_R (and like T_f in B)
        self.gear_ratio = mp["gear_ratio"]
        self.stuck, self.mode, self.friction, self.stop_at = True, self._stick_mode, 0.0, None

        # Applied torque at the motor shaft as a row over X, from the motor's own definition.
        self.motor.set_state(self._motor_state([1.0, 0.0], 0))
        v12 = self.motor.applied_torque(0.0)
        self.torque_row = np.zeros(N_X)
        self.torque_row[P] = v12
        self.torque_row[STRUCT] = -c_s[self.i_reaction]

        lti = _lti()
        self.discretize = lti.discretize
        self.systems = {}
        for regime in range(len(self.amp.regimes)):
            for stuck in (False, True):
                a, b = self._assemble(regime, stuck, vp, a_s, b_s, c_s)
                self.systems[regime, stuck] = lti.DiscretizationCache(a, b)
        self.h = self.h_ns * 1e-9

    # ------------------------------------------------------------ assembly
    def _assemble(self, regime, stuck, vp, a_s, b_s, c_s):
        """Continuous (A, B) of the coupled blocks for one limiter regime and friction mode."""
        a = np.zeros((N_X, N_X))
        b = np.zeros((N_X, N_U))
        amp = self.amp.regimes[regime]            # inputs [V_RC, omega_m, 1]
        a[AMP, AMP] = amp.a
        a[AMP, W] = amp.b[:, 1]
        b[AMP, V_RC] = amp.b[:, 0]
        b[AMP, ONE] = amp.b[:, 2]
        tau = vp["rolloff_time_constant"]         # valve lag driven by the coil current
        a[VALVE, 4] = 1.0 / tau
        a[VALVE, VALVE] = -1.0 / tau
        b[VALVE, I_RES] = 1.0 / tau
        motor = self.motor.sticking if stuck else self.motor.moving   # inputs [Q, T_R, T_f]
        mot = slice(P, W + 1)
        a[mot, mot] = motor.a
        a[mot, VALVE] = motor.b[:, 0] * vp["flow_gain"]
        b[mot, Q_RES] = motor.b[:, 0] * vp["flow_gain"]
        a[mot, STRUCT] = np.outer(motor.b[:, 1], c_s[self.i_reaction])
        b[mot, T_F] = motor.b[:, 2]
        a[STRUCT, STRUCT] = a_s                   # inputs [omega_m, T_d]
        a[STRUCT, W] = b_s[:, 0]
        b[STRUCT, T_D] = b_s[:, 1]
        return a, b

    # ------------------------------------------------------------ block logic
    def _motor_state(self, x, tick):
        return {"x": list(x), "stuck": self.stuck, "mode": self.mode,
                "friction": self.friction, "stop_at": self.stop_at, "tick": tick}

    def flow(self, x):
        """Valve no-load flow [in^3/s] of state x (the valve's own nonlinear map)."""
        if not self.nonlinear_valve:
            return self.flow_gain * x[VALVE]
        self.valve.set_state({"lagged": x[VALVE], "spool": self.spool})
        return self.valve.flow

    def valve_current(self, x):
        """Amplifier output current [mA] (clamped) of state x."""
        if abs(x[4]) <= self.current_limit:
            return x[4]
        self.amp.set_state({"z": list(x[AMP])})
        return self.amp.valve_current

    def reaction_torque(self, x):
        return self.c_s[self.i_reaction] @ x[STRUCT]

    def encoder(self, x):
        """(encoder angle [rad], counts) of state x, from the structure's own quantizer."""
        self.structure.set_state({"x": list(x[STRUCT])})
        return self.structure.outputs()[self.i_encoder], self.structure.encoder_counts()

    def _update_spool(self):
        if self.nonlinear_valve:
            self.valve.set_state({"lagged": self.x[VALVE], "spool": self.spool})
            self.valve.step(self.x[VALVE], 0.0)     # backlash only: a zero-length lag step
            self.spool = self.valve.get_state()["spool"]
        else:
            self.spool = self.x[VALVE]

    def _friction_sample(self, tick):
        x = self.x
        self.motor.set_state(self._motor_state(x[P:W + 1], tick))
        self.motor._sample(self.flow(x), self.reaction_torque(x) + self.bias)
        s = self.motor.get_state()
        self.stuck, self.mode = s["stuck"], s["mode"]
        self.friction, self.stop_at = s["friction"], s["stop_at"]

    # ------------------------------------------------------------ integration
    def _propagate(self, key, x, u, duration):
        sys_ = self.systems[key]
        if duration == self.h:
            ad, bd = sys_.get(duration)
        else:
            ad, bd = self.discretize(sys_.a, sys_.b, duration)
        return ad @ x + bd @ u

    def _advance(self, v_rc, t_d):
        """Advance X by one fine step with V_RC [V] and T_d [ft.lbf] held."""
        remaining = self.h
        u = np.zeros(N_U)
        u[V_RC], u[ONE], u[T_D] = v_rc, 1.0, t_d
        for _ in range(16):
            x = self.x
            stuck = self.mode == self._stick_mode
            regime = self.amp._regime(x[0], v_rc)
            duration, v_end = self.amp._segment(regime, x[0], v_rc, remaining)
            u[T_F] = 0.0 if stuck else self.friction + self.bias
            u[I_RES] = self.valve_current(x) - x[4]
            u[Q_RES] = self.flow(x) / self.flow_gain - x[VALVE]
            key = (regime, stuck)
            x_new = self._propagate(key, x, u, duration)
            if stuck and abs(self.torque_row @ x_new - self.bias) > self.static_friction:
                # break-away inside the piece: locate |T_a| = STC on the coupled solution
                side = math.copysign(1.0, self.torque_row @ x_new - self.bias)
                f = lambda tau: side * (self.torque_row @ self._propagate(key, x, u, tau)
                                        - self.bias) - self.static_friction   # noqa: E731
                tau = duration if f(0.0) >= 0 else brentq(f, 0.0, duration, xtol=1e-13, rtol=1e-14)
                if tau > 0:
                    x_new = self._propagate(key, x, u, tau)
                self.motor.set_state(self._motor_state(x_new[P:W + 1], 0))
                self.motor._break_away(self.torque_row @ x_new - self.bias)
                s = self.motor.get_state()
                self.stuck, self.mode, self.friction = s["stuck"], s["mode"], s["friction"]
                duration, v_end = tau, None
            self.x = x_new
            if v_end is not None:
                self.x[0] = v_end
            self._update_spool()
            remaining -= duration
            if remaining <= 1e-15:
                return
        raise RuntimeError("reference model: too many events inside one fine step")

    # ------------------------------------------------------------ run
    def run(self, record_step=1e-3, disturbance=lambda t: 0.0):
        """Simulate the case; return {signal: array} sampled every record_step [s] (see RECORDED)."""
        rec_ns = round(record_step * 1e9)
        if rec_ns % self.h_ns:
            raise ValueError("record_step must be a multiple of the fine step")
        end = round(self.case.stop_time * 1e9)
        self.x = np.zeros(N_X)
        self.spool = 0.0
        self.stuck, self.mode, self.friction, self.stop_at = True, self._stick_mode, 0.0, None
        self.law.reset()
        out = {k: [] for k in RECORDED}
        u_cmd = v_rc = 0.0
        tick = 0
        while True:
            t = tick * 1e-9
            if self.stop_at is not None and tick >= self.stop_at:
                self.x[W] = 0.0
                self.stuck, self.mode, self.stop_at = True, self._stick_mode, None
            if tick % self.period_ns == 0:
                angle, counts = self.encoder(self.x)
                u_cmd, _ = self.law.commit(counts, self.case.command(t))
                v_rc = self.dac.convert(u_cmd)
            if tick % self.friction_ns == 0:
                self._friction_sample(tick)
            if tick % rec_ns == 0:
                self._record(out, t, u_cmd, v_rc)
            if tick >= end:
                break
            self._advance(v_rc, disturbance(t))
            tick += self.h_ns
        return {k: np.asarray(v, dtype=float) for k, v in out.items()}

    def _record(self, out, t, u_cmd, v_rc):
        x = self.x
        angle, counts = self.encoder(x)
        out["time"].append(t)
        out["position_command"].append(self.case.command(t))
        out["rate_command"].append(u_cmd)
        out["rate_command_voltage"].append(v_rc)
        out["valve_current"].append(self.valve_current(x))
        out["flow"].append(self.flow(x))
        out["pressure"].append(x[P])
        out["motor_rate"].append(x[W])
        out["axis_rate"].append(math.degrees(x[W] / self.gear_ratio))
        out["encoder_angle"].append(angle)
        out["encoder_counts"].append(counts)
        out["stuck"].append(1.0 if self.mode == self._stick_mode else 0.0)


def simulate(case, h=1e-4, record_step=1e-3):
    """Convenience: run the reference model of `case`."""
    return ReferenceModel(case, h).run(record_step)


if __name__ == "__main__":     # quick look: python -m antenna_servo.validation.reference_model
    from .cases import limit_cycle_case
    r = simulate(limit_cycle_case(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0))
    print("pressure range", r["pressure"].min(), r["pressure"].max())
    print("counts range", r["encoder_counts"].min(), r["encoder_counts"].max())
