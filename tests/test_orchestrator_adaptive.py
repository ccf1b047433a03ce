"""The error-controlled communication step (orchestrator/adaptive.py) on the real FMUs."""
import subprocess
import sys

import numpy as np
import pytest

from antenna_servo.orchestrator import errors
from fmus_for_tests.fixtures import ROOT, package, ssp_file, system  # noqa: F401
from test_orchestrator_holds import (RATE_LOOP, V_STEP, linear_step_response, rate_loop,  # noqa: F401
                                     run_cli)

STEP = {"position_command": "step:3counts@0"}
LINKS = ("valve.valve_current", "motor.flow", "amplifier.motor_rate", "structure.motor_rate",
         "motor.load_torque")


def snapshot(instances):
    """Serialized FMU state and every Real output of each instance (bytes, values)."""
    out = {}
    for name, inst in instances.items():
        state = inst.fmu.getFMUstate()
        blob = bytes(inst.fmu.serializeFMUstate(state))
        inst.fmu.freeFMUstate(state)
        outs = tuple(inst.get_value(v.name) for v in inst.info.outputs if v.type == "Real")
        out[name] = (blob, outs)
    return out


def test_a_rejected_step_leaves_every_fmu_where_it_was(system):
    saved, checked = {}, []

    def observe(event, k, instances):
        if event == "saved":
            saved.clear()
            saved.update(snapshot(instances))
            saved["k"] = k
        else:
            assert k == saved["k"]
            now = snapshot(instances)
            for name in instances:
                assert now[name] == saved[name], f"{name} not restored at tick {k}"
            checked.append(k)

    tight = {dst: 1e-9 for dst in LINKS}      # every step that can shrink is rejected
    r = system.run(stop_time=0.2, inputs=STEP, error_control=tight, observe_steps=observe)
    st = r.step_stats
    assert st.rejected > 0 and len(checked) == st.rejected
    assert st.smallest == pytest.approx(r.plan.base_step)      # the floor: one tick
    assert r.complete and r.time[-1] == pytest.approx(0.2)


def test_error_controlled_step_adapts_and_reports(system):
    tol = {"valve.valve_current": 0.01, "motor.flow": 0.2, "amplifier.motor_rate": 0.0015,
           "structure.motor_rate": 0.0015, "motor.load_torque": 0.01}
    r = system.run(stop_time=1.0, inputs=STEP, error_control=tol)
    st = r.step_stats
    assert st.taken > 0 and st.smallest < st.largest
    assert st.largest <= 0.01 + 1e-12                          # never across a recorded row
    assert st.fmu_steps >= 4 * st.taken
    # recorded rows stay on the 10 ms grid, each once
    np.testing.assert_allclose(np.diff(r.time), 0.01, atol=1e-9)
    looser = system.run(stop_time=1.0, inputs=STEP, error_control={k: 4 * v for k, v in tol.items()})
    assert looser.step_stats.taken < st.taken


def test_error_controlled_run_meets_its_tolerance_on_the_rate_loop(rate_loop):
    """Linear rate loop against the independent linear model: the tighter the tolerance, the
    smaller the error, and a tolerance at half the 1 ms zero-order hold's largest defects (the
    estimate of the same quantity) gives no more than that step's error."""
    from antenna_servo import orchestrator
    from antenna_servo.servo import system as servo_system
    system = servo_system.load(rate_loop, parameters={"motor.coulomb_friction": 0.0,
                                                      "motor.static_friction": 0.0})
    fixed = system.run(stop_time=0.3, inputs={"rate_command_voltage": f"step:{V_STEP}@0"},
                       output_interval=0.01, hold="zoh")
    p, _ = linear_step_response(fixed.time)
    e_fixed = np.abs(fixed["motor.pressure"] - p).max()
    defect = {c.label.split(" -> ")[1]: c.max_defect for c in fixed.coupling if c.checked}
    results = []
    for scale in (0.5, 0.125):
        r = system.run(stop_time=0.3, inputs={"rate_command_voltage": f"step:{V_STEP}@0"},
                       output_interval=0.01, error_control={k: v * scale for k, v in defect.items()})
        results.append((np.abs(r["motor.pressure"] - p).max(), r.step_stats))
    (e1, s1), (e2, s2) = results
    assert e1 <= 1.2 * e_fixed
    assert e2 < e1 / 2 and s2.taken > s1.taken


def test_error_control_refuses_what_it_cannot_control(ssp_file):
    code, _, err = run_cli("run", ssp_file, "--stop-time", "0.1", "--quiet",
                           "--error-control", "amplifier.rate_command_voltage=0.1")
    assert code == errors.MismatchError.exit_code and "is not between two continuous" in err
    code, _, err = run_cli("run", ssp_file, "--stop-time", "0.1", "--quiet",
                           "--error-control", "valve.valve_current=-1")
    assert code == errors.StimulusError.exit_code and "positive finite" in err
    code, out, err = run_cli("run", ssp_file, "--stop-time", "0.2", "--quiet", "--summary",
                             "--input", "position_command=step:3counts@0",
                             "--error-control", "motor.load_torque=0.1N.m")
    assert code == 0, err
    assert "error-controlled step:" in out and "rejected" in out and "smallest" in out


def test_either_end_names_the_controlled_connection(ssp_file):
    """The source output names the connection as well as the destination input does (same
    run, bit for bit); an output that feeds two connections is refused, naming both."""
    from antenna_servo.servo import system as servo_system
    system = servo_system.load(ssp_file, parameter_set="az")
    runs = [system.run(stop_time=0.2, inputs={"position_command": "step:3counts@0"},
                       error_control={name: 0.005}, record=["valve.valve_current"])
            for name in ("valve.valve_current", "amplifier.valve_current")]
    np.testing.assert_array_equal(runs[0].data, runs[1].data)
    assert runs[0].step_stats.taken == runs[1].step_stats.taken > 0
    with pytest.raises(errors.UnknownReferenceError, match="feeds 2 connections") as e:
        system.run(stop_time=0.1, error_control={"motor.motor_rate": 0.001})
    assert "motor.motor_rate -> amplifier.motor_rate" in str(e.value)
    assert "motor.motor_rate -> structure.motor_rate" in str(e.value)
