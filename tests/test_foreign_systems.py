"""Systems of FMUs that were not written here (issue 11): small FMI 2.0 FMUs in C, compiled
here, that behave like typical third-party exports (no units, no declared dependencies,
Integer and Boolean variables, one that ends the simulation itself, a direct feedthrough
that closes a loop), alone and beside the project's blocks, checked against analytic
solutions and fmpy's own simulate_fmu."""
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
from foreign_fmus.build import build_all
from foreign_fmus.systems import GAIN, INTEGRATOR, SELECTOR, package, ssd
from fmus_for_tests.fixtures import FMU_DIR


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.mktemp("foreign"))


def _cli(*argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv], out=out)
    return code, out.getvalue(), err.getvalue()


def _loop(tmp_path, fmus, step):
    """x' = -x through a feedthrough gain of -1: x = exp(-t); neither FMU declares its
    dependencies, so Gauss-Seidel delays one link of the loop by a step."""
    text = ssd({"int": ("resources/integrator.fmu", INTEGRATOR), "g": ("resources/gain.fmu", GAIN)},
               [("int", "x", "g", "u"), ("g", "y", "int", "u")],
               parameters={"int.x0": 1.0, "g.a": -1.0}, base_step=step, stop_time=2.0)
    return package(tmp_path / f"loop{step}", text, fmus.values())


def test_the_foreign_fmus_are_valid_and_declare_nothing(fmus):
    for path in fmus.values():
        assert validate_fmu(str(path)) == []
        info = read_fmu(path)
        assert info.constraint.kind == "none" and not any(info.declared.values())
        assert all(v.unit is None for v in info.variables.values())


def test_an_undeclared_loop_runs_under_gauss_seidel_with_one_delayed_link(tmp_path, fmus):
    pkg = _loop(tmp_path, fmus, 0.01)
    code, out, err = _cli("plan", pkg)
    assert code == 0, err
    assert "osp:FixedStepAlgorithm in the SSD" in out and "base step 10 ms" in out
    assert "Gauss-Seidel delays by one step: int.x -> g.u" in out
    errors = []
    for h in (0.01, 0.005, 0.0025):
        r = orchestrator.load(_loop(tmp_path, fmus, h)).run(output_interval=0.1)
        assert r.algorithm == "gauss-seidel" and r.time[-1] == pytest.approx(2.0)
        errors.append(abs(r["int.x"][-1] - math.exp(-2.0)))
    # first order in the step (a held input and one step of delay)
    assert 1.7 < errors[0] / errors[1] < 2.3 and 1.7 < errors[1] / errors[2] < 2.3
    assert errors[-1] < 2e-3


def test_an_fmu_that_ends_the_simulation_stops_the_run_cleanly(tmp_path, fmus):
    text = ssd({"term": ("resources/terminator.fmu", INTEGRATOR), "g": ("resources/gain.fmu", GAIN)},
               [("term", "x", "g", "u"), ("term", "positive", "g", "enable"),
                (None, "cmd", "term", "u")],
               system_connectors=[("cmd", "input", "Real")],
               parameters={"term.x0": -1.0, "g.a": 2.0}, base_step=0.5, stop_time=20.0)
    pkg = package(tmp_path / "term", text, fmus.values())
    csv = tmp_path / "term.csv"
    code, _, err = _cli("run", pkg, "--input", "cmd=const:1", "--output-interval", "0.5",
                        "--csv", csv, "--quiet")
    assert code == 0, err
    r = orchestrator.load(pkg).run(inputs={"cmd": "const:1"}, output_interval=0.5)
    assert r.complete and r.ended_by == "term" and any("ended the simulation at t=9" in w
                                                        for w in r.warnings)
    # fmpy on the FMU alone stops at the same time with the same state
    ref = simulate_fmu(str(fmus["terminator"]), stop_time=20.0, step_size=0.5, output_interval=0.5,
                       start_values={"u": 1.0, "x0": -1.0}, output=["x", "steps"])
    assert r.time[-1] == ref["time"][-1] == 9.0
    assert r["term.x"][-1] == ref["x"][-1] and r["term.steps"][-1] == ref["steps"][-1] == 18
    # Integer and Boolean outputs are recorded; the Boolean link gates the gain
    x, pos, y = r["term.x"], r["term.positive"], r["g.y"]
    assert set(np.unique(pos)) == {0.0, 1.0} and np.all(pos == (x > 0))
    assert np.all(y == np.where(x > 0, 2.0 * x, 0.0))
    header = csv.read_text().splitlines()[0].split(",")
    assert header == ["time [s]", "term.u", "term.x", "term.steps", "term.positive", "g.y"]


def test_jacobi_iterates_a_contracting_algebraic_loop_at_initialization(tmp_path, fmus):
    # y1 = 0.5 y2 + 1, y2 = 0.5 y1: the fixed point is y1 = 4/3, y2 = 2/3
    text = ssd({"g1": ("resources/gain.fmu", GAIN), "g2": ("resources/gain.fmu", GAIN)},
               [("g1", "y", "g2", "u"), ("g2", "y", "g1", "u")],
               parameters={"g1.a": 0.5, "g1.b": 1.0, "g2.a": 0.5}, base_step=0.1, stop_time=0.3)
    pkg = package(tmp_path / "alg", text, fmus.values())
    r = orchestrator.load(pkg).run(algorithm="jacobi", output_interval=0.1)
    assert r["g1.y"][0] == pytest.approx(4 / 3, rel=1e-10)
    assert r["g2.y"][0] == pytest.approx(2 / 3, rel=1e-10)
    # a loop that does not contract is refused naming the links that still move
    text = text.replace('value="0.5"', 'value="2.0"')
    pkg = package(tmp_path / "div", text, fmus.values())
    with pytest.raises(orchestrator.errors.AlgebraicLoopError, match=r"g1\.y -> g2\.u \(by"):
        orchestrator.load(pkg).run(algorithm="jacobi")


def test_a_foreign_fmu_beside_the_projects_dac(tmp_path, fmus):
    """cmd (deg/s) -> foreign gain -> our DAC -> foreign integrator: x(t) = V t, with V the
    DAC's code for the command (19.48 V per deg/s, 12 bits over +-10 V, rounded)."""
    dac = [("rate_command", "input", "Real"), ("voltage", "output", "Real")]
    text = ssd({"g": ("resources/gain.fmu", GAIN), "dac": ("resources/dac.fmu", dac),
                "int": ("resources/integrator.fmu", INTEGRATOR)},
               [(None, "cmd", "g", "u"), ("g", "y", "dac", "rate_command"),
                ("dac", "voltage", "int", "u")],
               system_connectors=[("cmd", "input", "Real")], base_step=0.01, stop_time=1.0)
    pkg = package(tmp_path / "mixed", text, [*fmus.values(), FMU_DIR / "dac.fmu"])
    system = orchestrator.load(pkg)
    assert any("not checked" in n for n in system.load_notes)     # unitless foreign ends
    r = system.run(inputs={"cmd": "const:0.01"}, output_interval=0.1)
    lsb = 20.0 / 4096
    volts = math.floor(0.01 * 19.48 / lsb + 0.5) * lsb
    assert r["dac.voltage"][-1] == volts
    assert r["int.x"][-1] == pytest.approx(volts * 1.0, rel=1e-12)


def _selector(tmp_path, fmus, item):
    """A const input through the selector, its Enumeration parameter `mode` bound by item
    name in the SSD's inline SSV (SSP 1.0: <ssv:Enumeration value="Option 2"/>)."""
    text = ssd({"sel": ("resources/selector.fmu", SELECTOR)}, [(None, "cmd", "sel", "u")],
               system_connectors=[("cmd", "input", "Real")],
               parameters={"sel.a": 3.0, "sel.mode": item}, base_step=0.1, stop_time=0.5)
    return package(tmp_path / item.replace(" ", "_"), text, [fmus["selector"]])


def test_an_enumeration_parameter_is_bound_by_its_item_name(tmp_path, fmus):
    info = read_fmu(fmus["selector"])
    assert info.variables["mode"].items == {"Option 1": 0, "Option 2": 1}
    y = {}
    for item in ("Option 1", "Option 2"):
        system = orchestrator.load(_selector(tmp_path, fmus, item))
        assert system.parameters["sel"]["mode"] == info.variables["mode"].items[item]
        y[item] = system.run(inputs={"cmd": "const:2"}, output_interval=0.1)["sel.y"][-1]
    # the FMU's own code: y = a*u, negated in mode 1 ("Option 2")
    assert y == {"Option 1": 6.0, "Option 2": -6.0}


def test_an_unknown_enumeration_item_is_one_line_naming_the_items(tmp_path, fmus):
    code, _, err = _cli("check", _selector(tmp_path, fmus, "Option 3"))
    assert code == 6, err
    assert len(err.strip().splitlines()) == 1
    assert "sel.mode" in err and "'Option 3' is not an item of enumeration type 'Sign'" in err
    assert "items: Option 1, Option 2" in err and "SystemStructure.ssd" in err
