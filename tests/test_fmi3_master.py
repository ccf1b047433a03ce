"""The master runs FMI 3.0 FMUs (issue 25): the project's own FMI 3.0 test FMUs in C
(tests/fmi3_fmus), alone and beside FMI 2.0 FMUs (the foreign C ones and the servo's DAC),
in SSP 2.0 systems, checked against analytic solutions; FMI 3.0 types on connections, an FMU
that ends the run (terminateSimulation), one that refuses a step (discard)."""
import contextlib
import io
import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from antenna_servo import orchestrator
from antenna_servo.fmi.model_description import read_fmu
from antenna_servo.orchestrator.cli import main
from fmi3_fmus.build import build_all as build_fmi3
from fmus_for_tests.fixtures import FMU_DIR
from foreign_fmus.build import build_all as build_fmi2
from foreign_fmus.systems import GAIN, INTEGRATOR, package, ssd

SOURCE = [("y", "output", "Float64"), ("y32", "output", "Float32"), ("count", "output", "Int32"),
          ("positive", "output", "Boolean")]
LAG = [("u", "input", "Float64"), ("y", "output", "Float64")]
GAIN32 = [("u32", "input", "Float32"), ("y32", "output", "Float32")]
TERMINATOR = [("u", "input", "Float64"), ("x", "output", "Float64"), ("count", "output", "Int32")]
DAC = [("rate_command", "input", "Real"), ("voltage", "output", "Real")]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return {**build_fmi2(tmp_path_factory.mktemp("fmi2")), **build_fmi3(tmp_path_factory.mktemp("fmi3"))}


def _pkg(tmp_path, name, components, connections, fmus, **kw):
    files = {src.split("/")[-1] for src, _ in components.values()}
    paths = [p for p in [*fmus.values(), FMU_DIR / "dac.fmu"] if p.name in files]
    return package(tmp_path / name, ssd(components, connections, version="2.0", **kw), paths)


def _cli(*argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv], out=out)
    return code, out.getvalue(), err.getvalue()


def test_the_fmi3_fmus_are_valid_and_read_with_their_types_and_units(fmus):
    for name in ("source", "lag", "gain32", "terminator", "discarder"):
        assert validate_fmu(str(fmus[name])) == [], name
    src = read_fmu(fmus["source"])
    assert src.fmi_version == "3.0"
    y, y32, count, pos = (src.variables[n] for n in ("y", "y32", "count", "positive"))
    # FMI 3.0 Float64/Int32 are the master's Real/Integer; the FMU's own names are kept
    assert (y.type, y.fmi_type, y.unit) == ("Real", "Float64", "V")
    assert (y32.type, count.type, count.fmi_type, pos.type) == ("Float32", "Integer", "Int32", "Boolean")
    assert src.units.get("V").exponents[:4] == (1, 2, -3, -1)
    # declared dependencies: the lag does not feed through, the single-precision gain does
    assert read_fmu(fmus["lag"]).feedthrough["y"] == ()
    assert read_fmu(fmus["gain32"]).feedthrough["y32"] == ("u32",)
    assert not read_fmu(fmus["discarder"]).can_handle_variable_step


def test_an_fmi3_system_against_the_analytic_solution(tmp_path, fmus):
    """source (a step of 2 V, then a sine) -> lag: the lag is advanced exactly for a held
    input, so at the grid points y = 2 (1 - exp(-t/T)) to rounding; with a sine the held
    input's recurrence is matched to rounding and the continuous solution to O(h)."""
    comps = {"src": ("resources/source.fmu", SOURCE), "lag": ("resources/lag.fmu", LAG)}
    pkg = _pkg(tmp_path, "step", comps, [("src", "y", "lag", "u")], fmus, base_step=0.01,
               stop_time=2.0, parameters={"src.offset": 2.0, "src.amplitude": 0.0, "lag.T": 0.5})
    r = orchestrator.load(pkg).run(output_interval=0.01)
    assert r.time[-1] == pytest.approx(2.0) and len(r.time) == 201
    assert np.max(np.abs(r["lag.y"] - 2.0 * (1.0 - np.exp(-r.time / 0.5)))) < 1e-12
    assert np.array_equal(r["src.count"], np.arange(201))        # one fmi3DoStep per 10 ms

    h, T, w = 0.01, 0.5, 2.0
    pkg = _pkg(tmp_path, "sine", comps, [("src", "y", "lag", "u")], fmus, base_step=h,
               stop_time=3.0, parameters={"src.omega": w, "lag.T": T})
    r = orchestrator.load(pkg).run(output_interval=h)
    u = np.sin(w * r.time)
    y = np.zeros_like(u)
    for k in range(len(u) - 1):          # y_{k+1} = u_k + (y_k - u_k) exp(-h/T)
        y[k + 1] = u[k] + (y[k] - u[k]) * math.exp(-h / T)
    assert np.max(np.abs(r["lag.y"] - y)) < 1e-12
    # T y' + y = sin(w t), y(0) = 0
    exact = (np.sin(w * r.time) - w * T * np.cos(w * r.time) + w * T * np.exp(-r.time / T)) \
        / (1 + (w * T) ** 2)
    err = np.max(np.abs(r["lag.y"] - exact))
    assert 1e-4 < err < w * h            # the held input's half-step lag: ~ w h / 2 |G|


def test_fmi3_and_fmi2_fmus_mixed_with_the_projects_dac(tmp_path, fmus):
    """FMI 3.0 source (deg/s) -> the servo's FMI 2.0 DAC -> FMI 3.0 lag (V) -> FMI 2.0
    integrator: the DAC's code for the command, the lag's exact step response, and the
    integrator's sum of the held lag output, against closed forms."""
    c, T, h = 0.1, 0.2, 0.01
    comps = {"src": ("resources/source.fmu", SOURCE), "dac": ("resources/dac.fmu", DAC),
             "lag": ("resources/lag.fmu", LAG), "int": ("resources/integrator.fmu", INTEGRATOR)}
    conns = [("src", "y", "dac", "rate_command"), ("dac", "voltage", "lag", "u"),
             ("lag", "y", "int", "u")]
    # the source's y is in V: connected to the DAC's deg/s it is refused, naming both units
    pkg = _pkg(tmp_path, "wrong", comps, conns, fmus, base_step=h, stop_time=1.0)
    code, _, err = _cli("check", pkg)
    assert code == 7 and "src.y -> dac.rate_command: unit V -> deg/s" in err, err
    comps["src"] = ("resources/rate_source.fmu", SOURCE)         # its outputs in deg/s
    pkg = _pkg(tmp_path, "mixed", comps, conns, fmus, base_step=h, stop_time=1.0,
               parameters={"src.offset": c, "src.amplitude": 0.0, "lag.T": T})
    system = orchestrator.load(pkg)
    assert {i.fmi_version for i in system.infos.values()} == {"2.0", "3.0"}
    code, out, err = _cli("check", pkg)
    assert code == 0 and "  src: rate_source.fmu (FMI 3.0)" in out and \
        "  dac: dac.fmu (FMI 2.0)" in out, out + err
    r = system.run(output_interval=h)
    lsb = 20.0 / 4096
    volts = math.floor(c * 19.48 / lsb + 0.5) * lsb
    assert np.all(r["dac.voltage"] == volts)
    assert np.max(np.abs(r["lag.y"] - volts * (1.0 - np.exp(-r.time / T)))) < 1e-12
    # x_k = h * sum_{j<k} y_j (the integrator holds its input over a step)
    x = h * np.concatenate([[0.0], np.cumsum(r["lag.y"][:-1])])
    assert np.max(np.abs(r["int.x"] - x)) < 1e-12
    exact = volts * (r.time - T * (1.0 - np.exp(-r.time / T)))
    assert np.max(np.abs(r["int.x"] - exact)) <= h / 2 * volts / T * r.time[-1]


def test_fmi3_types_on_connections(tmp_path, fmus):
    """Int32 -> an FMI 2.0 Integer, Boolean -> Boolean, Float64 -> Real across versions, and a
    Float32 connection with a linear transformation, computed in single precision."""
    comps = {"src": ("resources/source.fmu", SOURCE), "g": ("resources/gain.fmu", GAIN),
             "g32": ("resources/gain32.fmu", GAIN32)}
    conns = [("src", "y", "g", "u"), ("src", "count", "g", "mode"), ("src", "positive", "g", "enable"),
             ("src", "y32", "g32", "u32")]
    pkg = _pkg(tmp_path, "types", comps, conns, fmus, base_step=0.1, stop_time=7.0,
               parameters={"src.omega": 1.0, "g.a": 3.0, "g32.k": 3.0},
               transformations={3: (2.0, 0.5)})
    r = orchestrator.load(pkg).run(output_interval=0.1)
    y, count, pos = r["src.y"], r["src.count"], r["src.positive"]
    assert np.array_equal(count, np.arange(len(r.time))) and set(np.unique(pos)) == {0.0, 1.0}
    # the FMI 2.0 gain: 3 y, negated while its mode (the source's count) is 1, 0 unless enabled
    expected = np.where(pos == 1, np.where(count == 1, -3.0, 3.0) * y, 0.0)
    assert np.array_equal(r["g.y"], expected)
    f32 = np.float32
    u32 = (2.0 * np.sin(r.time).astype(f32).astype(float) + 0.5).astype(f32)
    assert np.array_equal(r["g32.y32"], (f32(3.0) * u32).astype(float))
    # a Float32 output cannot feed a Float64 input
    bad = _pkg(tmp_path, "f32", {"src": comps["src"], "lag": ("resources/lag.fmu", LAG)},
               [("src", "y32", "lag", "u")], fmus, base_step=0.1)
    code, _, err = _cli("check", bad)
    assert code == 7 and "src.y32 -> lag.u: type Float32 -> Real" in err, err


@pytest.mark.parametrize("discard", [False, True])
def test_an_fmi3_fmu_ends_the_simulation_with_terminate_simulation(tmp_path, fmus, discard):
    """x' = 1 until stop_time = 0.35 s inside the fourth 0.1 s step: the run stops there
    successfully, at the FMU's lastSuccessfulTime (with fmi3OK or fmi3Discard)."""
    comps = {"term": ("resources/terminator.fmu", TERMINATOR)}
    pkg = _pkg(tmp_path, f"term{discard}", comps, [(None, "cmd", "term", "u")], fmus,
               system_connectors=[("cmd", "input", "Float64")], base_step=0.1, stop_time=5.0,
               parameters={"term.stop_time": 0.35, "term.discard_on_end": discard})
    code, _, err = _cli("run", pkg, "--input", "cmd=const:1", "--quiet")
    assert code == 0, err
    r = orchestrator.load(pkg).run(inputs={"cmd": "const:1"}, output_interval=0.1)
    assert r.complete and r.ended_by == "term"
    assert any("term ended the simulation at t=0.35 s (terminateSimulation)" in w
               for w in r.warnings), r.warnings
    assert r.time[-1] == pytest.approx(0.3) and r["term.count"][-1] == 3
    assert r["term.x"][-1] == pytest.approx(0.3, rel=1e-12)


def test_an_fmi3_fmu_that_refuses_a_step_fails_the_run_with_its_reason(tmp_path, fmus):
    comps = {"src": ("resources/source.fmu", SOURCE), "d": ("resources/discarder.fmu", LAG)}
    pkg = _pkg(tmp_path, "disc", comps, [("src", "y", "d", "u")], fmus, base_step=0.1,
               parameters={"d.max_step": 0.05})
    code, _, err = _cli("run", pkg, "--quiet")
    assert code == 10
    assert "d (discarder.fmu): fmi3DoStep at t=0 s returned discard: step 0.1 s is longer " \
           "than max_step 0.05 s" in err, err


def test_fmpy_runs_the_fmi3_lag_as_the_master_does(tmp_path, fmus):
    ref = simulate_fmu(str(fmus["lag"]), stop_time=1.0, step_size=0.01, output_interval=0.01,
                       start_values={"u": 2.0, "T": 0.5}, output=["y"])
    assert np.max(np.abs(ref["y"] - 2.0 * (1.0 - np.exp(-ref["time"] / 0.5)))) < 1e-12


def test_fmi3_states_serve_the_error_controlled_step_and_a_supervised_run(tmp_path, fmus):
    """The variable step saves and restores the FMI 3.0 FMUs' states (fmi3Get/SetFMUState)
    and a supervised child runs them bit for bit as in-process; an FMU that cannot vary its
    step is refused for it, by name."""
    comps = {"src": ("resources/source.fmu", SOURCE), "a": ("resources/lag.fmu", LAG),
             "b": ("resources/lag.fmu", LAG)}
    hints = {"a": 0.01, "b": 0.01}
    pkg = _pkg(tmp_path, "chain", comps, [("src", "y", "a", "u"), ("a", "y", "b", "u")], fmus,
               hints=hints, base_step=0.01, stop_time=2.0,
               parameters={"src.omega": 3.0, "a.T": 0.3, "b.T": 0.2})
    system = orchestrator.load(pkg)
    plain = system.run(output_interval=0.1)
    assert np.array_equal(system.run(output_interval=0.1, isolate=True)["b.y"], plain["b.y"])
    r = system.run(output_interval=0.1, error_control={"b.u": 1e-4})
    assert r.step_stats is not None and r.step_stats.rejected > 0
    fine = system.run(output_interval=0.1, step=0.00125)
    assert np.max(np.abs(r["b.y"] - fine["b.y"])) < np.max(np.abs(plain["b.y"] - fine["b.y"]))
    comps["b"] = ("resources/discarder.fmu", LAG)
    pkg = _pkg(tmp_path, "fixed", comps, [("src", "y", "a", "u"), ("a", "y", "b", "u")], fmus,
               hints=hints, base_step=0.01, stop_time=2.0)
    with pytest.raises(orchestrator.errors.UnsupportedError, match="error_control: b cannot take a "
                       "variable communication step"):
        orchestrator.load(pkg).run(error_control={"b.u": 1e-4})


def test_a_stimulus_on_a_single_precision_input_is_refused_by_name(tmp_path, fmus):
    comps = {"g32": ("resources/gain32.fmu", GAIN32)}
    pkg = _pkg(tmp_path, "stim32", comps, [(None, "cmd", "g32", "u32")], fmus,
               system_connectors=[("cmd", "input", "Float32")], base_step=0.1)
    code, _, err = _cli("run", pkg, "--input", "cmd=const:1", "--quiet")
    assert code == 12 and "--input cmd: g32.u32 is a Float32 input; stimuli drive Real" in err, err
