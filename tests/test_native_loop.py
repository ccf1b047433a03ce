"""The compiled tick loop (orchestrator/native_loop.c) against the generated Python loop: the
same bits at every tick, on the servo (Gauss-Seidel and Jacobi, multi-rate, zoh/foh/soh, a
start time and a shorter last step), on foreign C FMUs (an effort/flow bond, an FMU that ends
the run with fmi2Discard), with factors and offsets, a NaN, a doStep error, and supervised."""
from pathlib import Path

import numpy as np
import pytest

from antenna_servo import orchestrator
from antenna_servo.orchestrator import native_loop
from foreign_fmus.build import build_all
from foreign_fmus.systems import GAIN, INTEGRATOR, MASS, SPRING, ssd
from foreign_fmus.systems import package as foreign_package
from fmus_for_tests.fixtures import (nan_source_fmu, package, ssp_file, source_package,  # noqa: F401
                                     system)

STEP = {"position_command": "step:3counts@0"}


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    return build_all(tmp_path_factory.mktemp("foreign"))


def both(system, **options):
    """(Python loop's Result, C loop's Result) of the same run, every tick recorded."""
    options.setdefault("output_interval", 0)
    py = system.run(loop="python", **options)
    c = system.run(loop="c", **options)
    assert py.loop.startswith("python") and c.loop == "c"
    return py, c


def same(py, c):
    assert py.columns == c.columns and len(py.time) == len(c.time) > 1
    assert np.array_equal(py.time, c.time)
    assert np.array_equal(py.data, c.data, equal_nan=True)    # bit for bit, every tick
    assert [(x.label, x.max_defect, x.peak) for x in py.coupling] == \
        [(x.label, x.max_defect, x.peak) for x in c.coupling]
    assert py.warnings == c.warnings and py.ended_by == c.ended_by


@pytest.mark.parametrize("algorithm, hold, start", [("gauss-seidel", None, None),
                                                    ("jacobi", "zoh", None),
                                                    ("gauss-seidel", "foh", 0.25)])
def test_the_servo_gives_the_same_bits_in_both_loops(system, algorithm, hold, start):
    # 2.015 s: the last ticks are a shorter step of the 50 ms blocks (the tail)
    py, c = both(system, stop_time=2.015, start_time=start, inputs=STEP, algorithm=algorithm,
                 hold=hold)
    same(py, c)
    assert c.plan.hyperperiod > 1 and len({b.factor for b in c.plan.blocks.values()}) > 1
    assert py.error_estimate == c.error_estimate and c.error_estimate is not None
    # the run moved: a limit cycle's pressure, not a constant
    assert np.ptp(c["motor.pressure"]) > 10


def test_an_effort_flow_bond_of_foreign_fmus_is_the_same_in_both_loops(tmp_path, foreign):
    text = ssd({"m": ("resources/mass.fmu", MASS), "k": ("resources/spring.fmu", SPRING)},
               [("m", "v", "k", "v"), ("k", "F", "m", "F")], parameters={"k.k": 4.0},
               base_step=0.002, stop_time=3.0)
    system = orchestrator.load(foreign_package(tmp_path / "bond", text, foreign.values()))
    for algorithm in ("gauss-seidel", "jacobi"):
        py, c = both(system, algorithm=algorithm)
        same(py, c)
        # against the analytic v = cos(2t), to the first-order coupling error of the step
        assert np.max(np.abs(c["m.v"] - np.cos(2 * c.time))) < 0.05


def test_an_fmu_that_ends_the_run_by_discard_ends_it_at_the_same_tick(tmp_path, foreign):
    text = ssd({"term": ("resources/terminator.fmu", INTEGRATOR), "g": ("resources/gain.fmu", GAIN)},
               [("term", "x", "g", "u"), (None, "cmd", "term", "u")],
               system_connectors=[("cmd", "input", "Real")],
               parameters={"term.x0": -1.0, "g.a": 2.0}, base_step=0.5, stop_time=20.0)
    system = orchestrator.load(foreign_package(tmp_path / "term", text, foreign.values()))
    py, c = both(system, inputs={"cmd": "const:1"})
    same(py, c)
    assert c.ended_by == "term" and c.time[-1] == 9.0      # Integer and Boolean columns too
    assert c["term.steps"][-1] == 18 and set(np.unique(c["term.positive"])) == {0.0, 1.0}


def _source(tmp_path, fmu, mode):
    """The nan_source FMU (mode: 0 NaN, 1 doStep error, 2 a warning, all at 0.5 s) driving the
    valve through a factor and an offset."""
    return orchestrator.load(source_package(Path(tmp_path) / f"src{mode}", fmu, mode, (3.0, 0.25)))


def test_factors_offsets_and_a_warning_are_the_same_in_both_loops(tmp_path, nan_source_fmu):
    py, c = both(_source(tmp_path, nan_source_fmu, 2), stop_time=1.0,
                 record=["source.current", "valve.valve_current", "valve.flow"])
    same(py, c)
    assert c["valve.valve_current"][-1] == 0.1 * 3.0 + 0.25
    assert any("nan_source" in w for w in c.warnings)


@pytest.mark.parametrize("mode, error", [(0, orchestrator.errors.NonFiniteError),
                                         (1, orchestrator.errors.FmuError)])
def test_a_nan_or_an_error_stops_both_loops_with_the_same_message_and_rows(
        tmp_path, nan_source_fmu, mode, error):
    system = _source(tmp_path, nan_source_fmu, mode)
    outcomes = []
    for loop in ("python", "c"):
        with pytest.raises(error) as exc:
            system.run(stop_time=1.0, output_interval=0, loop=loop)
        outcomes.append((str(exc.value), exc.value.result))
    (m_py, r_py), (m_c, r_c) = outcomes
    assert m_py == m_c and "t=0.5" in m_c
    assert np.array_equal(r_py.time, r_c.time) and np.array_equal(r_py.data, r_c.data)
    assert len(r_c.time) > 400


def test_a_supervised_run_of_the_c_loop_sends_the_python_loops_rows(system):
    py = system.run(stop_time=1.0, inputs=STEP, loop="python")
    c = system.run(stop_time=1.0, inputs=STEP, loop="c", isolate=True)
    same(py, c)


def test_what_the_c_loop_cannot_run_falls_back_or_is_refused(tmp_path, foreign, system):
    # a Boolean connection: the Python loop runs it (auto), and `c` says why it cannot
    text = ssd({"term": ("resources/terminator.fmu", INTEGRATOR), "g": ("resources/gain.fmu", GAIN)},
               [("term", "x", "g", "u"), ("term", "positive", "g", "enable")],
               base_step=0.5, stop_time=2.0)
    typed = orchestrator.load(foreign_package(tmp_path / "typed", text, foreign.values()))
    assert typed.run().loop == "python (Integer, Boolean or Enumeration connections)"
    with pytest.raises(orchestrator.errors.UnsupportedError, match="C loop cannot run"):
        typed.run(loop="c")
    # real-time pacing's per-tick code is Python's
    assert system.run(stop_time=0.1, real_time=1000, inputs=STEP).loop.startswith("python (Pacing")
    # the library is built once and verified from the cache; its source is fixed text
    assert native_loop.library() is native_loop.library()
