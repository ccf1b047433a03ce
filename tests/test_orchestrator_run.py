"""Running systems: schedules, coupling schemes, stimuli, monitor, recorder, state restore."""
import math

import numpy as np
import pytest

from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
from antenna_servo.orchestrator import errors
from fmus_for_tests.fixtures import FMU_DIR, nan_source_fmu, package, source_package, ssp_file, system  # noqa: F401

STEP = {"position_command": "step:3counts@0"}
COUNT = 2 * math.pi / 2**20


def test_multi_rate_equals_single_rate_under_gauss_seidel(system):
    # The controller holds its output between samples and the DAC is memoryless, so stepping
    # them every 50 ms must give exactly what stepping them at the plant's step gives.
    for hold, factor in (("zoh", 50), (None, 20)):       # the plant at 1 ms, and at 2.5 ms (soh)
        a = system.run(stop_time=1.0, inputs=STEP, hold=hold)
        b = system.run(stop_time=1.0, inputs=STEP, uniform=True, hold=hold)
        assert a.plan.blocks["controller"].factor == factor
        assert b.plan.blocks["controller"].factor == 1
        assert a.plan.step_of("motor") == b.plan.step_of("motor")
        assert a.columns == b.columns
        np.testing.assert_array_equal(a.data, b.data)
    assert np.ptp(a["pressure"]) > 10      # the step did drive the loop


def _dac(u):
    """The DAC as its docstring specifies: 19.48 V per deg/s, 12 bits over +-10 V, round half up."""
    lsb = 20.0 / 4096
    return np.clip(np.floor(np.asarray(u) * 19.48 / lsb + 0.5), -2048, 2047) * lsb


def test_gauss_seidel_has_no_feedthrough_delay_and_jacobi_one_step(system):
    rec = ["controller.rate_command", "dac.voltage", "amplifier.rate_command_voltage"]
    gs = system.run(stop_time=2.0, inputs=STEP, output_interval=0.05, record=rec)
    ja = system.run(stop_time=2.0, inputs=STEP, output_interval=0.05, record=rec, algorithm="jacobi")
    # GS: the DAC converts the controller's output of the same instant (rows are 50 ms apart)
    np.testing.assert_array_equal(gs["dac.voltage"], _dac(gs["controller.rate_command"]))
    np.testing.assert_array_equal(gs["amplifier.rate_command_voltage"], gs["dac.voltage"])
    # Jacobi: the DAC's output lags the controller's by one controller period
    u, v = ja["controller.rate_command"], ja["dac.voltage"]
    np.testing.assert_array_equal(v[1:], _dac(u[:-1]))
    assert np.any(v != _dac(u))
    assert np.ptp(u) > 0


def test_coupling_defect_equals_the_largest_change_over_one_step(system):
    # Recording every base step, the defect of valve.flow -> motor.flow (motor stepped every
    # 1 ms with the flow of the step's start) is the largest change of the flow over a step.
    r = system.run(stop_time=1.0, inputs=STEP, output_interval=0.001, hold="zoh",
                   record=["valve.flow", "motor.flow"])
    (c,) = [c for c in r.coupling if c.label == "valve.flow -> motor.flow"]
    expected = np.max(np.abs(np.diff(r["valve.flow"])))
    assert c.max_defect == pytest.approx(expected, rel=1e-12)
    assert c.peak == pytest.approx(np.max(np.abs(r["valve.flow"])), rel=1e-12)
    assert c.checked and c.unit == "in3/s"
    # a sampled source is exact by construction: not checked against the tolerance
    (s,) = [c for c in r.coupling if c.label.startswith("dac.voltage")]
    assert not s.checked


def test_coupling_tolerance_warns(system):
    r = system.run(stop_time=0.5, inputs=STEP, coupling_tolerance=1e-6)
    assert any("coupling defect of valve.flow -> motor.flow" in w for w in r.warnings)
    r = system.run(stop_time=0.5, inputs=STEP, coupling_tolerance=10.0)
    assert not any("coupling defect" in w for w in r.warnings)


def test_stimuli_with_units(system):
    rec = ["controller.position_command", "structure.disturbance_torque"]
    r = system.run(stop_time=0.6, output_interval=0.05, record=rec,
                   inputs={"position_command": ["step:3counts@0.2", "ramp:0.001deg/s@0.1~0.4"],
                           "disturbance_torque": "sine:100N.m,2,90"})
    t = r.time
    # the controller samples its input every 50 ms, recorded rows are on those instants
    expected = np.where(t >= 0.2 - 1e-12, 3 * COUNT, 0) + math.radians(0.001) * (np.clip(t, 0.1, 0.4) - 0.1)
    np.testing.assert_allclose(r["controller.position_command"], expected, rtol=1e-12, atol=1e-18)
    ftlbf = 1.3558179483314004
    np.testing.assert_allclose(r["structure.disturbance_torque"],
                               100 / ftlbf * np.sin(2 * math.pi * 2 * t + math.pi / 2), rtol=1e-9, atol=1e-9)


def test_csv_input_file(system, tmp_path):
    f = tmp_path / "in.csv"
    f.write_text("time,position_command [deg]\n0,0\n1,0.001\n")
    r = system.run(stop_time=1.0, output_interval=0.05, input_file=f, record=["controller.position_command"])
    np.testing.assert_allclose(r["controller.position_command"], np.radians(0.001 * r.time), rtol=1e-9)


def test_bad_stimuli(system):
    with pytest.raises(errors.UnknownReferenceError, match=r"no system input 'speed'"):
        system.run(stop_time=0.1, inputs={"speed": "step:1@0"})
    with pytest.raises(errors.StimulusError, match=r"unit 'psi' cannot be converted to 'rad'"):
        system.run(stop_time=0.1, inputs={"position_command": "step:1psi@0"})
    with pytest.raises(errors.StimulusError, match=r"unknown stimulus kind 'square'"):
        system.run(stop_time=0.1, inputs={"position_command": "square:1@0"})


def test_csv_streams_what_the_api_returns(system, tmp_path):
    out = tmp_path / "r.csv"
    r = system.run(stop_time=1.0, inputs=STEP, csv=out)
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["time [s]"] + [f"{c} [{r.units[c]}]" if r.units[c] else c for c in r.columns]
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[:, 0], r.time)
    for j, name in enumerate(r.columns, 1):
        np.testing.assert_array_equal(table[:, j], r[name])
    # the same rows as a DataFrame, Parquet and .mat
    import pyarrow.parquet as pq
    from scipy.io import loadmat
    df = r.to_dataframe()
    np.testing.assert_array_equal(df.index.values, r.time)
    np.testing.assert_array_equal(df["motor.pressure"].values, r["motor.pressure"])
    assert df.attrs["units"]["motor.pressure"] == "psi"
    pt = pq.read_table(r.write_parquet(tmp_path / "r.parquet"))
    np.testing.assert_array_equal(pt.column("motor.pressure").to_numpy(), r["motor.pressure"])
    assert pt.schema.field("motor.pressure").metadata[b"unit"] == b"psi"
    m = loadmat(r.write_mat(tmp_path / "r.mat"))
    np.testing.assert_array_equal(m["data"], r.data)
    assert [str(c[0]) for c in m["columns"].ravel()] == list(r.columns)
    assert r.time[-1] == 1.0 and len(r.time) == 101


def test_system_outputs_are_aliases_with_their_transformation(system):
    r = system.run(stop_time=0.2, inputs=STEP)
    np.testing.assert_array_equal(r["axis_rate"], r["motor.bullgear_rate"])   # Fig. 9(b)
    assert r.units["pressure"] == "psi"


def test_step_doubling_check_restores_the_state_exactly(system):
    plain = system.run(stop_time=1.0, inputs=STEP)
    checked = system.run(stop_time=1.0, inputs=STEP, check_step=0.5)
    np.testing.assert_array_equal(plain.data, checked.data)
    sc = checked.step_check
    assert sc["window"] == 0.5 and sc["half_step"] == sc["step"] / 2
    err = sc["error"]["motor.pressure"]
    assert 0 < err < 0.5 * sc["range"]["motor.pressure"]


def test_runs_repeat_in_one_process(system):
    a = system.run(stop_time=0.3, inputs=STEP)
    b = system.run(stop_time=0.3, inputs=STEP)
    np.testing.assert_array_equal(a.data, b.data)


def test_forced_step_and_refusal(system):
    r = system.run(stop_time=0.2, inputs=STEP, step=0.0005)
    assert r.plan.base_step == 0.0005 and r.complete
    assert r.plan.step_of("motor") == 0.0005               # the step asked for, not 2.5 ms
    with pytest.raises(errors.StepError, match=r"exceeds amplifier's largest accurate step 1 ms"):
        system.run(stop_time=0.2, step=0.002, hold="zoh")
    with pytest.raises(errors.StepError, match=r"exceeds amplifier's largest accurate step 2.5 ms"):
        system.run(stop_time=0.2, step=0.005)


def test_real_time_pacing_reports_overruns(system):
    r = system.run(stop_time=0.1, inputs=STEP, real_time=1.0)
    assert r.complete and isinstance(r.overruns, int) and r.overruns >= 0


def test_bad_parameter_fails_initialization_with_the_fmus_reason(ssp_file):
    sysm = servo_system.load(ssp_file, parameters={"valve.rolloff_time_constant": -1.0})
    with pytest.raises(errors.FmuError, match=r"valve \(valve.fmu\): fmi2ExitInitializationMode returned "
                                              r"\w+: .*rolloff_time_constant"):
        sysm.run(stop_time=0.1)


@pytest.mark.parametrize("mode,error,code", [(0, errors.NonFiniteError, 11), (1, errors.FmuError, 10)])
def test_fmu_going_bad_mid_run_keeps_the_results(tmp_path, nan_source_fmu, mode, error, code):
    pkg = source_package(tmp_path / "p", nan_source_fmu, mode)
    sysm = servo_system.load(pkg)
    out = tmp_path / "partial.csv"
    with pytest.raises(error) as info:
        sysm.run(stop_time=1.0, csv=out)
    assert info.value.exit_code == code
    msg = str(info.value)
    assert "source (nan_source.fmu)" in msg and "t=0.5" in msg
    if mode == 0:
        assert "output 'current' became nan" in msg
    else:
        assert "fmi2DoStep" in msg and "refusing the step" in msg
    lines = out.read_text().splitlines()
    assert lines[0].startswith("time [s],")
    last = float(lines[-1].split(",")[0])
    assert 0.45 <= last <= 0.5 and len(lines) > 40
    partial = info.value.result
    assert len(partial.time) == len(lines) - 1 and not partial.complete


def test_keep_bounds_the_rows_in_memory_and_they_equal_the_full_run():
    """keep=S holds only the last S seconds (a ring buffer), equal to the tail of a full run."""
    from antenna_servo import orchestrator
    from antenna_servo.servo import system as servo_system
    from conftest import ROOT
    ssp = ROOT / "build" / "antenna_servo.ssp"
    system = servo_system.load(ssp)
    full = system.run(stop_time=3.0, inputs={"position_command": "step:3counts@0"})
    tail = system.run(stop_time=3.0, inputs={"position_command": "step:3counts@0"}, keep=0.5)
    n = len(tail.time)
    assert n < len(full.time) // 4
    assert np.array_equal(tail.time, full.time[-n:])
    assert np.array_equal(tail.data, full.data[-n:])
    assert tail.time[0] <= 3.0 - 0.5


def test_observers_decide_what_the_compiled_loop_runs(system):
    # The Engine alone only steps and exchanges; recording and timing exist in its generated
    # loop only when their observers are attached, and then do their job.
    import dataclasses
    from antenna_servo.fmi.instance import Instance
    from antenna_servo.orchestrator.algorithm import Engine, EngineConfig
    from antenna_servo.orchestrator.execution import RunOptions
    from antenna_servo.orchestrator.observers import Recording, RowList, Timing
    plan = system.plan()
    insts = {n: Instance(system.infos[n], n) for n in system.components}
    try:
        for n, inst in insts.items():
            inst.setup(0.0, 0.1, system.parameters[n])
        # no stimulus: the links between components only, numbered 0..n-1 as the Engine wants
        links = [dataclasses.replace(l, index=i)
                 for i, l in enumerate(l for l in system.links if l.src is not None)]
        config = EngineConfig(system.order, plan, links, system.feedthrough, "gauss-seidel",
                              0.0, 100, {})
        bare = Engine(insts, config).source()
        assert "record(" not in bare and "clock()" not in bare and "MX[" not in bare
        rows, timing = RowList(), Timing()
        engine = Engine(insts, config, [Recording(["motor.pressure"], 10, [rows]), timing])
        assert "if k % record_every == 0: record(k, t)" in engine.source() and "clock()" in engine.source()
        engine.initialize()
        engine.run()
        assert [k for k, _, _ in rows.rows] == list(range(0, 101, 10))   # every 10 ticks and t_end
        assert timing.total[0] > 0.0
    finally:
        for inst in insts.values():
            inst.close()
    with pytest.raises(errors.OptionError, match="--keep"):
        RunOptions(keep=-1.0)
    with pytest.raises(errors.UnknownReferenceError, match="algorithm 'euler'"):
        RunOptions(algorithm="euler")


def test_by_default_the_per_step_defect_warns_only_without_the_error_estimate(system):
    """The servo's default run has a 23 % per-step defect on the valve current just after each
    DAC step and a converged result: the estimate judges it, the local defect does not warn."""
    r = system.run(stop_time=2.0, inputs=STEP)
    worst = max((c for c in r.coupling if c.checked), key=lambda c: c.relative)
    assert worst.relative > r.coupling_tolerance == 0.2
    assert r.error_estimate is not None and not any("coupling defect" in w for w in r.warnings)
    r = system.run(stop_time=2.0, inputs=STEP, error_estimate=False)
    assert any("coupling defect" in w for w in r.warnings)
