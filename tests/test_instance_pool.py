"""Instances made once and reused by supervised runs (orchestrator.supervisor.InstancePool, what
each study worker keeps): the first run and every later one give the same bits as a run on
fresh instances, each run's own parameters apply, and a run that fails leaves the pool as it was."""
import numpy as np
import pytest

from antenna_servo.orchestrator.errors import FmuError, UnsupportedError
from antenna_servo.orchestrator.supervisor import InstancePool
from antenna_servo.servo import system as servo_system
from antenna_servo.studies import worker
from antenna_servo.studies.spec import Figure
from fmus_for_tests.fixtures import package, ssp_file  # noqa: F401

RUN = dict(stop_time=1.0, inputs={"position_command": "step:3counts@0"}, error_estimate=False,
           isolate=True)


def test_pooled_runs_give_the_bits_of_fresh_instances_with_each_runs_parameters(ssp_file):
    az = servo_system.load(ssp_file, parameter_set="az")
    other = servo_system.load(ssp_file, parameter_set="az", parameters={"valve.hysteresis": 0.02})
    pool = InstancePool()
    first = az.run(pool=pool, **RUN)
    made = dict(pool._made)
    changed = other.run(pool=pool, **RUN)
    # a run that fails in its child (an FMU error at initialization) does not touch the pool
    bad = servo_system.load(ssp_file, parameter_set="az", parameters={"motor.inertia": -1.0})
    with pytest.raises(FmuError, match="inertia"):
        bad.run(pool=pool, **RUN)
    later = az.run(pool=pool, **RUN)
    assert pool._made == made and len(made) == len(az.components)       # made once
    fresh, fresh_other = az.run(**RUN), other.run(**RUN)
    assert np.array_equal(first.data, fresh.data) and np.array_equal(later.data, fresh.data)
    assert np.array_equal(changed.data, fresh_other.data)
    assert not np.array_equal(changed.data, first.data)                  # its own parameters
    assert first.warnings == later.warnings == fresh.warnings


def test_a_pool_serves_supervised_runs_only(ssp_file):
    az = servo_system.load(ssp_file, parameter_set="az")
    with pytest.raises(UnsupportedError, match="supervised runs only"):
        az.run(pool=InstancePool(), **dict(RUN, isolate=False))


def test_a_study_worker_keeps_one_pool(ssp_file):
    data = ssp_file.read_bytes()
    experiment = {"stop_time": 0.5, "algorithm": "gauss-seidel", "output_interval": 0.01,
                  "stimulus": {"position_command": "step:3counts@0"}, "parameter_set": "az"}
    figures = [Figure("p2p", "peak_to_peak", "pressure")]
    a = worker.simulate(data, experiment, {"valve.hysteresis": 0.0}, figures)
    pool = worker.POOL
    b = worker.simulate(data, experiment, {"valve.hysteresis": 0.0}, figures)
    assert a["status"] == b["status"] == "ok" and worker.POOL is pool and pool._made
    assert a["figures"] == b["figures"]


def test_a_system_with_other_parameters_is_the_system_loaded_with_them(ssp_file):
    base = servo_system.load(ssp_file, parameter_set="az")
    params = {"valve.hysteresis": 0.02, "controller.sample_period": 0.025}
    loaded = servo_system.load(ssp_file, parameter_set="az", parameters=params)
    derived = base.with_parameters(params)
    assert derived.parameters == loaded.parameters and derived.constraints == loaded.constraints
    assert derived.parameter_origins == loaded.parameter_origins
    assert derived.load_notes == loaded.load_notes and derived.overrides == params
    assert derived.plan().describe() == loaded.plan().describe()      # the 25 ms sample period
    a = derived.run(stop_time=0.5, inputs={"position_command": "step:3counts@0"})
    b = loaded.run(stop_time=0.5, inputs={"position_command": "step:3counts@0"})
    assert np.array_equal(a.data, b.data) and a.warnings == b.warnings
    assert base.parameters["valve"].get("hysteresis") != 0.02 and base.overrides == {}
