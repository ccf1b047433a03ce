"""Any legal SSP name works, and no name or number from the input becomes code (issue 9 item 1).

Packages whose system inputs carry awkward names (dash, bracket, space, dot, quotes, and a name
that would have run a shell command had it been pasted into the compiled schedule) are run
through the real command line on the real FMUs; each stimulus must reach its FMU input.
"""
import csv as csvmod
import re
import subprocess
import sys

import numpy as np
import pytest

from antenna_servo.orchestrator import errors
from fmus_for_tests.fixtures import FMU_DIR, ROOT, _need_fmus
from fmus_for_tests.ssp_text import (CONNECTIONS, SYSTEM_CONNECTORS, ssd_text, write_package,
                                     zip_package)

POSITION = 1.25e-5      # rad, the step on the position command
TORQUE = 37.5           # ft.lbf, the constant disturbance


def run_cli(*args):
    p = subprocess.run([sys.executable, "-m", "antenna_servo.orchestrator", *map(str, args)], cwd=ROOT,
                       capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def renamed_package(folder, position_name, torque_name, transformations=None):
    """The test system with its two system inputs renamed (torque_name None: the disturbance
    input has no system connector, so it is fed as the component input)."""
    rename = {"position_command": position_name, "disturbance_torque": torque_name}
    sysconn = [(rename.get(n, n), k, u) for n, k, u in SYSTEM_CONNECTORS
               if not (n == "disturbance_torque" and torque_name is None)]
    conns = [(sc, rename.get(sv, sv) if sc is None else sv, dc, dv) for sc, sv, dc, dv in CONNECTIONS
             if not (sc is None and sv == "disturbance_torque" and torque_name is None)]
    ssd = ssd_text(system_connectors=sysconn, connections=conns, transformations=transformations)
    return zip_package(write_package(folder / "pkg", FMU_DIR, ssd=ssd), folder / "p.ssp")


def recorded(path):
    with open(path, newline="") as f:
        rows = list(csvmod.reader(f))
    head = [re.sub(r" \[[^\]]*\]$", "", h) for h in rows[0]]     # names without their units
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    return {h: data[:, i] for i, h in enumerate(head)}


def injection(marker):
    """A name that, pasted into generated source as S_<name>[k], runs `touch marker` (no '.'
    or '=' in it, so it is neither split by --input nor mistaken for 'comp.input')."""
    code = f"import os; os.system('touch {marker}')".encode()
    return f"a[0] if exec(bytes([{','.join(map(str, code))}])) else S_a"


@pytest.mark.parametrize("position_name,torque_name", [
    ("pos-cmd [rad]", "disturbance torque"),
    ("position.command", "d'i\"st"),
    ("{inject}", None),
])
def test_system_input_names_drive_their_stimuli(tmp_path, position_name, torque_name):
    _need_fmus()
    marker = tmp_path / "INJECTED"
    position_name = position_name.replace("{inject}", injection(marker))
    ssp = renamed_package(tmp_path, position_name, torque_name)
    out = tmp_path / "r.csv"
    torque_target = torque_name if torque_name is not None else "structure.disturbance_torque"
    code, _, err = run_cli("run", ssp, "--stop-time", "0.2", "--output-interval", "0.05", "--quiet",
                           "--input", f"{position_name}=step:{POSITION}@0.1",
                           "--input", f"{torque_target}=const:{TORQUE}",
                           "--record", "controller.position_command",
                           "--record", "structure.disturbance_torque", "--csv", out)
    assert code == 0, err
    assert not marker.exists(), "a system-input name was executed"
    r = recorded(out)
    np.testing.assert_array_equal(r["controller.position_command"],
                                  np.where(r["time"] >= 0.1 - 1e-12, POSITION, 0.0))
    np.testing.assert_array_equal(r["structure.disturbance_torque"], np.full(len(r["time"]), TORQUE))


@pytest.mark.parametrize("factor,offset,what", [
    ("NaN", "0", "factor='NaN' is not finite"),
    ("1", "INF", "offset='INF' is not finite"),
    ("1e300", "0", "factor='1e300' is absurd"),
])
def test_unusable_transformation_is_refused_naming_the_connection(tmp_path, factor, offset, what):
    _need_fmus()
    link = ("motor", "motor_rate", "amplifier", "motor_rate")
    ssp = renamed_package(tmp_path, "position_command", "disturbance_torque",
                          transformations={link: (factor, offset)})
    code, _, err = run_cli("run", ssp, "--stop-time", "0.1", "--quiet")
    assert code == errors.CorruptFileError.exit_code, err
    assert err.startswith("error: ") and err.strip().count("\n") == 0
    assert "connection motor.motor_rate -> amplifier.motor_rate" in err and what in err


def test_finite_transformation_factors_are_applied_by_value(tmp_path):
    """Factor and offset reach the FMU as values (not text): the recorded input is exactly
    factor * stimulus + offset, including a factor whose repr is long."""
    _need_fmus()
    factor, offset = 1 / 3, -2.5e-7
    link = (None, "position_command", "controller", "position_command")
    ssp = renamed_package(tmp_path, "position_command", "disturbance_torque",
                          transformations={link: (factor, offset)})
    out = tmp_path / "r.csv"
    code, _, err = run_cli("run", ssp, "--stop-time", "0.1", "--output-interval", "0.05", "--quiet",
                           "--input", f"position_command=const:{POSITION}",
                           "--record", "controller.position_command", "--csv", out)
    assert code == 0, err
    np.testing.assert_array_equal(recorded(out)["controller.position_command"],
                                  np.full(3, POSITION * factor + offset))
