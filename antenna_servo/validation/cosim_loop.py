"""A plain Gauss-Seidel co-simulation of the six built FMUs, driven with fmpy.

The cross-check master of the validation (independent of orchestrator/):
fixed communication step h, every block stepped every h (the controller keeps
its own 50 ms clock and holds its output between samples).  Order within a
step [t, t+h]:
    structure outputs at t -> controller (reads encoder(t), R(t); feeds through)
    -> dac -> amplifier (V_RC, motor rate at t) -> valve (current at t+h)
    -> motor (flow at t+h, reaction torque at t) -> structure (motor rate at t+h)
so the sampled controller adds no delay and each continuous block sees its
upstream neighbour's newest output.  The FMU state save/restore used by the
linearization is here too (`get_states`/`set_states`, JSON of our own format).
"""
import json
import math

import numpy as np

from antenna_servo.fmi.instance import open_instance
from antenna_servo.fmus.blocks import NAMES
from antenna_servo.fmus.native import state_frame

from . import physics

BLOCKS = NAMES


def _flatten(params):
    """{name: value} with list values flattened to name[i] (1-based), as the FMUs name them."""
    flat = {}
    for name, value in params.items():
        if isinstance(value, (list, tuple)):
            for i, v in enumerate(value, start=1):
                flat[f"{name}[{i}]"] = v
        else:
            flat[name] = value
    return flat


def case_parameters(case):
    """{block: {FMU variable: value}} for a cases.Case."""
    c = case.controller
    ctrl = {k: c[k] for k in ("mode", "sample_period", "rate_limit", "counts_per_rev",
                              "kp", "ki", "kd")}
    for name in ("a", "b", "c", "d"):
        for i, row in enumerate(c[name], start=1):
            for j, v in enumerate(row, start=1):
                ctrl[f"{name.upper()}[{i},{j}]"] = v
    params = {"controller": ctrl, "dac": dict(case.dac)}
    for block in ("amplifier", "valve", "motor", "structure"):
        params[block] = _flatten(case.block_parameters(block))
    return params


class Block:
    """One FMU instance with name-based and value-reference access."""

    def __init__(self, block, fmu_dir, instance):
        self.instance = open_instance(fmu_dir / f"{block}.fmu", instance, logging_on=False)
        self.vars = self.instance.info.variables
        self.fmu = self.instance.fmu

    def vr(self, name):
        return self.vars[name].vr

    def initialize(self, params):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            v = self.vars[name]
            if v.type == "Integer":
                self.fmu.setInteger([v.vr], [int(value)])
            else:
                self.fmu.setReal([v.vr], [float(value)])
        self.fmu.exitInitializationMode()

    def get_state(self):
        """The FMU's serialized state as a dict ({"time", "inputs", "model", ...})."""
        st = self.fmu.getFMUstate()
        data = self.fmu.serializeFMUstate(st)
        self.fmu.freeFMUstate(st)
        self._frame, payload = state_frame.unpack(data)    # the native layer's versioned frame
        return json.loads(payload)

    def set_state(self, state):
        st = self.fmu.deSerializeFMUstate(state_frame.pack(self._frame, json.dumps(state).encode()))
        self.fmu.setFMUstate(st)
        self.fmu.freeFMUstate(st)

    def close(self):
        self.instance.close()


class CoSimulation:
    """The six FMUs of a case, coupled by a fixed-step Gauss-Seidel loop."""

    _count = 0

    def __init__(self, case, h=1e-3, fmu_dir=physics.BUILD_FMUS):
        CoSimulation._count += 1
        self.case = case
        self.h_ns = round(h * 1e9)
        params = case_parameters(case)
        self.b = {}
        for block in BLOCKS:
            blk = Block(block, fmu_dir, f"{block}_{CoSimulation._count}")
            blk.initialize(params[block])
            self.b[block] = blk
        self.gear_ratio = params["motor"]["gear_ratio"]
        self.time_ns = 0

    def close(self):
        for blk in self.b.values():
            blk.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------ stepping
    def step(self, t_ns, h_ns, command_rad, disturbance=0.0):
        """One Gauss-Seidel communication step [t, t+h]; returns the controller's (U, V_RC) at t."""
        b = self.b
        t, h = t_ns * 1e-9, h_ns * 1e-9
        s, c, d, a, v, m = (b[k].fmu for k in ("structure", "controller", "dac", "amplifier",
                                                "valve", "motor"))
        r = self._refs
        counts, t_r = s.getReal(r["s_out"])
        c.setReal(r["c_in"], [counts, command_rad])
        u_cmd = c.getReal(r["c_out"])[0]
        c.doStep(t, h)
        d.setReal(r["d_in"], [u_cmd])
        v_rc = d.getReal(r["d_out"])[0]
        d.doStep(t, h)
        w = m.getReal(r["m_rate"])[0]
        a.setReal(r["a_in"], [v_rc, w])
        a.doStep(t, h)
        i = a.getReal(r["a_out"])[0]
        v.setReal(r["v_in"], [i])
        v.doStep(t, h)
        q = v.getReal(r["v_out"])[0]
        m.setReal(r["m_in"], [q, t_r])
        m.doStep(t, h)
        w = m.getReal(r["m_rate"])[0]
        s.setReal(r["s_in"], [w, disturbance])
        s.doStep(t, h)
        return u_cmd, v_rc

    @property
    def _refs(self):
        if not hasattr(self, "_r"):
            b = self.b
            self._r = {
                "s_out": [b["structure"].vr(n) for n in ("encoder_counts", "reaction_torque")],
                "s_in": [b["structure"].vr(n) for n in ("motor_rate", "disturbance_torque")],
                "s_rec": [b["structure"].vr("encoder_angle")],
                "c_in": [b["controller"].vr(n) for n in ("encoder_counts", "position_command")],
                "c_out": [b["controller"].vr("rate_command")],
                "d_in": [b["dac"].vr("rate_command")],
                "d_out": [b["dac"].vr("voltage")],
                "a_in": [b["amplifier"].vr(n) for n in ("rate_command_voltage", "motor_rate")],
                "a_out": [b["amplifier"].vr("valve_current")],
                "v_in": [b["valve"].vr("valve_current")],
                "v_out": [b["valve"].vr("flow")],
                "m_in": [b["motor"].vr(n) for n in ("flow", "load_torque")],
                "m_rate": [b["motor"].vr("motor_rate")],
                "m_rec": [b["motor"].vr(n) for n in ("pressure", "motor_rate")],
                "m_stuck": [b["motor"].vr("stuck")],
            }
        return self._r

    def run(self, record_step=1e-3, disturbance=lambda t: 0.0):
        """Simulate the case to its stop time; {signal: array} every record_step [s].

        Signals and units as reference_model.RECORDED.  Recorded values are the
        blocks' outputs at the recording instant (before that step is taken).
        """
        rec_ns = round(record_step * 1e9)
        if rec_ns % self.h_ns:
            raise ValueError("record_step must be a multiple of the communication step")
        end = round(self.case.stop_time * 1e9)
        out = {k: [] for k in ("time", "position_command", "rate_command",
                               "rate_command_voltage", "valve_current", "flow", "pressure",
                               "motor_rate", "axis_rate", "encoder_angle", "encoder_counts",
                               "stuck")}
        tick = self.time_ns
        u_cmd = v_rc = 0.0
        while True:
            t = tick * 1e-9
            cmd = self.case.command(t)
            recording = tick % rec_ns == 0 or tick >= end
            if recording:
                pre = self._snapshot()          # every output at t, before the step
            if tick >= end:
                self._record(out, t, cmd, u_cmd, v_rc, pre)
                break
            u_cmd, v_rc = self.step(tick, self.h_ns, cmd, disturbance(t))
            if recording:
                self._record(out, t, cmd, u_cmd, v_rc, pre)
            tick += self.h_ns
        self.time_ns = tick
        return {k: np.asarray(v, dtype=float) for k, v in out.items()}

    def _snapshot(self):
        """(counts, encoder angle, P, w, i, Q, stuck): the blocks' outputs now."""
        r, b = self._refs, self.b
        counts, _ = b["structure"].fmu.getReal(r["s_out"])
        angle = b["structure"].fmu.getReal(r["s_rec"])[0]
        p, w = b["motor"].fmu.getReal(r["m_rec"])
        i = b["amplifier"].fmu.getReal(r["a_out"])[0]
        q = b["valve"].fmu.getReal(r["v_out"])[0]
        stuck = b["motor"].fmu.getBoolean(r["m_stuck"])[0]
        return counts, angle, p, w, i, q, stuck

    def _record(self, out, t, cmd, u_cmd, v_rc, pre):
        counts, angle, p, w, i, q, stuck = pre
        out["time"].append(t)
        out["position_command"].append(cmd)
        out["rate_command"].append(u_cmd)
        out["rate_command_voltage"].append(v_rc)
        out["valve_current"].append(i)
        out["flow"].append(q)
        out["pressure"].append(p)
        out["motor_rate"].append(w)
        out["axis_rate"].append(math.degrees(w / self.gear_ratio))
        out["encoder_angle"].append(angle)
        out["encoder_counts"].append(counts)
        out["stuck"].append(1.0 if stuck else 0.0)

    # ------------------------------------------------------------ state
    def get_states(self):
        return {k: blk.get_state() for k, blk in self.b.items()}

    def set_states(self, states):
        for k, st in states.items():
            self.b[k].set_state(st)


def simulate(case, h=1e-3, record_step=1e-3):
    """Convenience: co-simulate `case` at communication step h [s]."""
    with CoSimulation(case, h) as cs:
        return cs.run(record_step)
