"""Hardware-tuned variants made without editing fmus/build.py (python -m antenna_servo.fmus.variant), checked
against the original's interface, and swapped in with renamed ports and converted units."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
from fmus_for_tests.fixtures import FMU_DIR, ROOT, ssp_file, package  # noqa: F401

PY = sys.executable
STEP = {"position_command": "step:3counts@0"}


def variant(*args):
    p = subprocess.run([PY, "-m", "antenna_servo.fmus.variant", *map(str, args)], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


def test_a_measured_flow_table_becomes_a_valve_that_fits(tmp_path):
    table = tmp_path / "flow.csv"
    currents, flows = [-10.0, -4.0, 0.0, 3.0, 10.0], [-350.0, -150.0, 0.0, 120.0, 372.0]
    table.write_text("current [mA],flow [in3/s]\n" + "\n".join(f"{c},{f}" for c, f in
                                                               zip(currents, flows)) + "\n")
    out = tmp_path / "valve_lab7.fmu"
    code, stdout, err = variant("table", "--csv", table, "--name", "valve_lab7", "--out", out)
    assert code == 0 and "fits valve's interface" in stdout, err
    # the table is the variant's default flow curve: a held current gives the interpolated flow
    from fmpy import simulate_fmu
    r = simulate_fmu(str(out), stop_time=0.2, step_size=1e-3, start_values={"valve_current": 2.0},
                     output=["flow"])
    assert r["flow"][-1] == pytest.approx(np.interp(2.0, currents, flows), rel=1e-6)
    # and it runs in the servo in place of the valve
    system = servo_system.load(ssp_file_path(tmp_path), parameter_set="az", swaps={"valve": out})
    result = system.run(stop_time=2.0, inputs=STEP)
    assert result.complete and np.ptp(result["motor.pressure"]) > 100


def ssp_file_path(tmp_path):
    return ROOT / "build" / "antenna_servo.ssp"


@pytest.mark.parametrize("text,words", [
    ("current [A],flow [in3/s]\n0,0\n1,38\n", "must be in mA"),
    ("current [mA],flow [in3/s]\n1,38\n0,0\n", "strictly increasing"),
    ("amps,flow\n0,0\n1,2\n", "needs columns")])
def test_bad_tables_are_refused_in_one_line(tmp_path, text, words):
    table = tmp_path / "t.csv"
    table.write_text(text)
    code, _, err = variant("table", "--csv", table, "--name", "valve_bad", "--out", tmp_path / "x.fmu")
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err


def _renamed_valve(folder):
    """A copy of the valve whose output `flow` is called `q`, under module names of its own."""
    src = ROOT / "antenna_servo" / "fmus" / "hydraulics"
    script = (src / "valve.py").read_text()
    renamed = script.replace("from valve_flow import", "from my_valve_flow import")
    renamed = renamed.replace('self.output("flow"', 'self.output("q"').replace("self.flow =", "self.q =")
    assert renamed.count('"q"') == 1 and renamed != script
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "my_valve.py").write_text(renamed)
    (folder / "my_valve_flow.py").write_text((src / "valve_flow.py").read_text())
    return folder / "my_valve.py", folder / "my_valve_flow.py"


def test_a_class_variant_with_renamed_ports_needs_and_takes_a_port_map(tmp_path):
    script, physics = _renamed_valve(tmp_path / "src")
    out = tmp_path / "my_valve.fmu"
    code, _, err = variant("class", script, "--module", physics, "--like", "valve", "--out", out)
    assert code == 7 and "output 'flow' is missing" in err, err
    ports = tmp_path / "ports.json"
    ports.write_text(json.dumps({"flow": "q"}))
    code, stdout, err = variant("class", script, "--module", physics, "--like", "valve",
                                "--out", out, "--port-map", ports)
    assert code == 0 and "fits" in stdout, err
    # same physics under another port name: the swapped run equals the original exactly
    ssp = ROOT / "build" / "antenna_servo.ssp"
    base = servo_system.load(ssp, parameter_set="az").run(stop_time=3.0, inputs=STEP)
    swapped = servo_system.load(ssp, parameter_set="az", swaps={"valve": out},
                                port_maps={"valve": ports}).run(stop_time=3.0, inputs=STEP)
    np.testing.assert_array_equal(swapped["motor.pressure"], base["motor.pressure"])
    assert "valve.q" in swapped.columns
    # without the map the swap is refused, naming the connector
    with pytest.raises(orchestrator.errors.MismatchError, match="connector 'flow'"):
        servo_system.load(ssp, parameter_set="az", swaps={"valve": out})


def test_a_swapped_block_with_another_compatible_unit_is_converted(tmp_path):
    """A DAC variant that takes its rate command in rad/s (and converts it back to deg/s
    itself): swapped into the servo, the master converts deg/s -> rad/s on its input link, so
    the run equals the original."""
    src = ROOT / "antenna_servo" / "fmus" / "controller"
    script = (src / "dac.py").read_text()
    new = script.replace("from dac_quantizer import", "from dac_rad_quantizer import")
    new = new.replace('self.input("rate_command", 0.0, "deg/s"', 'self.input("rate_command", 0.0, "rad/s"')
    new = new.replace("self.model.convert(self.rate_command)",
                      f"self.model.convert(self.rate_command * {180 / math.pi!r})")
    assert new.count('"rad/s"') == 1 and f"{180 / math.pi!r}" in new
    folder = tmp_path / "src"
    folder.mkdir()
    (folder / "dac_rad.py").write_text(new)
    (folder / "dac_rad_quantizer.py").write_text((src / "dac_quantizer.py").read_text())
    out = tmp_path / "dac_rad.fmu"
    code, stdout, err = variant("class", folder / "dac_rad.py", "--module",
                                folder / "dac_rad_quantizer.py", "--like", "dac", "--out", out)
    assert code == 0 and "converted when swapped" in stdout, err
    ssp = ROOT / "build" / "antenna_servo.ssp"
    rec = ["dac.*", "motor.pressure"]
    base = servo_system.load(ssp, parameter_set="az").run(stop_time=3.0, inputs=STEP, record=rec)
    system = servo_system.load(ssp, parameter_set="az", swaps={"dac": out})
    assert any("converted" in n for n in system.load_notes)
    swapped = system.run(stop_time=3.0, inputs=STEP, record=rec)
    np.testing.assert_allclose(swapped["dac.voltage"], base["dac.voltage"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(swapped["motor.pressure"], base["motor.pressure"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(swapped["dac.rate_command"], base["dac.rate_command"] * math.pi / 180,
                               rtol=1e-12)


def test_flow_units_in_typographic_spelling_and_the_shipped_example_are_read(tmp_path):
    from antenna_servo.fmi.units import ascii_name
    from antenna_servo.fmus.variant import EXAMPLE_TABLE, read_table
    assert [ascii_name(u) for u in ("in³/s", "ft·lbf", "°/s", "ft*lbf", "in^3/s", "µrad")] == \
        ["in3/s", "ft.lbf", "deg/s", "ft.lbf", "in3/s", "urad"]
    table = tmp_path / "flow.csv"
    table.write_text("flow [in³/s],current [mA]\n-383,-10\n0,0\n383,10\n", encoding="utf-8")
    assert read_table(table) == ([-10.0, 0.0, 10.0], [-383.0, 0.0, 383.0])
    currents, flows = read_table(EXAMPLE_TABLE)       # the README's example, shipped
    assert len(currents) == 9 and currents[0] == -10.0 and flows[-1] == 348.9
    table.write_text("current [mA],flow [m³/s]\n0,0\n1,1\n", encoding="utf-8")
    with pytest.raises(Exception, match="must be in in3/s, not m3/s"):
        read_table(table)
