"""The command line (exit codes, one-line errors, help) and block swaps."""
import subprocess
import sys

import numpy as np
import pytest

from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
from antenna_servo.orchestrator import errors
from antenna_servo.orchestrator.cli import main
from fmus_for_tests.fixtures import ROOT, package, ssp_file, system, valve_variant  # noqa: F401


def run_cli(*args):
    p = subprocess.run([sys.executable, "-m", "antenna_servo.orchestrator", *map(str, args)], cwd=ROOT,
                       capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    d = tmp_path_factory.mktemp("variants")
    return {"gain": valve_variant(d / "a", "valve_gain", flow_gain=30.0),
            "renamed": valve_variant(d / "b", "valve_renamed", rename_output=("flow", "flow_rate")),
            "unit": valve_variant(d / "c", "valve_unit", unit="V")}


def test_help_for_the_program_and_each_subcommand():
    code, out, _ = run_cli("--help")
    assert code == 0 and "{run,plan,check,params,compare}" in out and "exit codes" in out
    # studies are the console command's, not the master's: the master's help says so by omission
    code, _, err = run_cli("sweep", "--help")
    assert code == 2 and "invalid choice: 'sweep'" in err
    for sub in ("run", "plan", "check"):
        code, out, _ = run_cli(sub, "--help")
        assert code == 0 and "--parameter-set" in out
    code, out, _ = run_cli("run", "--help")
    assert "--real-time" in out and "--check-step" in out and "step:VALUE[@T0]" in out


def test_plan_prints_each_block_constraint_and_step(ssp_file):
    code, out, err = run_cli("plan", ssp_file, "--parameter-set", "az")
    assert code == 0, err
    # the default: soh between the plant's blocks, which then step at 2.5 x their 1 ms
    assert "base step 2.5 ms" in out
    assert "controller  sampled, period 50 ms (sample_period)" in out
    assert "50 ms      20  its sample period" in out
    assert "amplifier   continuous, step <= 2.5 ms (max_step 1 ms x 2.5, soh)" in out
    assert "valve.flow -> motor.flow: soh" in out
    assert "structure.encoder_counts -> controller.encoder_counts: zoh (controller is sampled" in out
    code, out, err = run_cli("plan", ssp_file, "--parameter-set", "az", "--hold", "zoh")
    assert code == 0, err
    assert "base step 1 ms" in out and "amplifier   continuous, step <= 1 ms (max_step)" in out
    code, out, err = run_cli("plan", ssp_file, "--step", "0.0005")
    assert code == 0, err
    assert "0.5 ms       1  the step asked for (--step)" in out


def test_forced_step_refused_with_reason_and_exit_code(ssp_file):
    code, out, err = run_cli("plan", ssp_file, "--step", "0.003")
    assert code == errors.StepError.exit_code
    assert err.strip().count("\n") == 0 and "exceeds amplifier's largest accurate step" in err
    assert "Traceback" not in err


def test_run_writes_csv_plot_and_summary(ssp_file, tmp_path):
    csv, png = tmp_path / "r.csv", tmp_path / "r.png"
    code, out, err = run_cli("run", ssp_file, "--parameter-set", "az", "--stop-time", "4",
                             "--input", "position_command=step:3counts@0", "--csv", csv, "--plot", png,
                             "--summary", "--quiet")
    assert code == 0, err
    assert "step chosen: base 2.5 ms; controller 50 ms" in out and "real time" in out
    assert "amplifier 2.5 ms" in out and "holds: soh on 5 connections, zoh on" in out
    assert "pressure" in out and "peak-to-peak" in out and "encoder counts" in out
    assert png.stat().st_size > 10000 and png.read_bytes()[:4] == b"\x89PNG"
    header = csv.read_text().splitlines()[0].split(",")
    assert header[0] == "time [s]" and "motor.pressure [psi]" in header
    import json
    meta = json.loads(csv.with_suffix(".json").read_text())
    assert meta["parameter_set"] == "az" and meta["stimuli"] == {"position_command": ["step:3counts@0"]}
    assert meta["status"] == "complete" and meta["plan"]["base_step_s"] == 0.0025
    assert meta["plan"]["blocks"]["motor"]["step_s"] == 0.0025
    assert meta["plan"]["holds"]["valve.flow -> motor.flow"] == "soh"
    assert meta["plan"]["holds"]["structure.encoder_counts -> controller.encoder_counts"] == "zoh"
    assert len(meta["package_sha256"]) == 64 and meta["columns"]["motor.pressure"] == "psi"


@pytest.mark.parametrize("args,code,text", [
    (["run", "missing.ssp"], 3, "missing.ssp: file not found"),
    (["run", "{ssp}", "--parameter", "motor.nope=1"], 6, "has no variable 'nope'"),
    (["run", "{ssp}", "--stop-time", "0.1", "--input", "position_command=step:1psi"], 12, "cannot be converted"),
    (["run", "{ssp}", "--swap", "pump={ssp}"], 6, "no component 'pump'"),
    (["run", "{ssp}", "--stop-time", "0.1", "--parameter", "valve.rolloff_time_constant=-1"], 10,
     "rolloff_time_constant"),
])
def test_bad_input_gives_one_line_and_a_distinct_exit_code(ssp_file, args, code, text):
    rc, out, err = run_cli(*[a.replace("{ssp}", str(ssp_file)) for a in args])
    assert rc == code, err
    assert err.startswith("error: ") and text in err and err.strip().count("\n") == 0


def test_debug_shows_the_traceback(ssp_file):
    rc, _, err = run_cli("run", ssp_file, "--parameter", "motor.nope=1", "--debug")
    assert rc == 6 and "Traceback" in err


def test_swap_runs_the_variant(ssp_file, variants):
    base = servo_system.load(ssp_file, parameter_set="az")
    swapped = servo_system.load(ssp_file, parameter_set="az", swaps={"valve": variants["gain"]})
    assert swapped.infos["valve"].path.name == "valve_gain.fmu"
    a = base.run(stop_time=0.5, inputs={"position_command": "step:3counts@0"}, record=["valve.*"])
    b = swapped.run(stop_time=0.5, inputs={"position_command": "step:3counts@0"}, record=["valve.*"])
    # the variant's flow gain is 30 instead of 38.3 in3/s per mA: flow/spool ratio shows it
    i = np.nonzero(np.abs(b["valve.spool_current"]) > 1e-6)[0]
    np.testing.assert_allclose(b["valve.flow"][i] / b["valve.spool_current"][i], 30.0, rtol=1e-9)
    j = np.nonzero(np.abs(a["valve.spool_current"]) > 1e-6)[0]
    np.testing.assert_allclose(a["valve.flow"][j] / a["valve.spool_current"][j], 38.3, rtol=1e-9)


def test_swap_with_a_different_interface_is_refused_with_what_differs(ssp_file, variants):
    with pytest.raises(errors.MismatchError) as info:
        servo_system.load(ssp_file, swaps={"valve": variants["renamed"]})
    msg = str(info.value)
    assert "valve: swapped FMU" in msg and "connector 'flow': no such variable in the FMU" in msg
    with pytest.raises(errors.MismatchError, match=r"connector 'valve_current': unit mA but the FMU's is V"):
        servo_system.load(ssp_file, swaps={"valve": variants["unit"]})
    rc, _, err = run_cli("check", ssp_file, "--swap", f"valve={variants['renamed']}")
    assert rc == errors.MismatchError.exit_code and "flow" in err


def test_main_returns_exit_codes_in_process(ssp_file, capsys):
    assert main(["plan", str(ssp_file)]) == 0
    assert "base step" in capsys.readouterr().out
    assert main(["plan", str(ssp_file), "--step", "0.0003"]) == errors.StepError.exit_code


def test_params_lists_every_parameter_with_unit_tag_and_origin(ssp_file, tmp_path):
    import json
    from fmpy import read_model_description
    code, out, err = run_cli("params", ssp_file, "--parameter-set", "az", "--format", "json")
    assert code == 0, err
    rows = json.loads(out)
    # one row per parameter of every component's FMU (counted independently with fmpy)
    system = servo_system.load(ssp_file)
    expected = sum(1 for c in system.components for v in
                   read_model_description(str(system.infos[c].path)).modelVariables
                   if v.causality == "parameter")
    assert len(rows) == expected
    sf = next(r for r in rows if (r["component"], r["name"]) == ("motor", "static_friction"))
    assert sf["value"] == 53.48 and sf["unit"] == "ft.lbf" and sf["tag"] == "paper"
    assert sf["origin"] == "FMU default"        # the test package's az.ssv does not set it
    inertia = next(r for r in rows if (r["component"], r["name"]) == ("motor", "inertia"))
    assert inertia["value"] == 1.0 and inertia["origin"].endswith("az.ssv")
    assert any(r["tag"] == "assumed" for r in rows)
    code, out, _ = run_cli("params", ssp_file, "--component", "motor")
    assert code == 0 and all(line.startswith(("parameter", "motor.")) for line in out.splitlines())
    code, _, err = run_cli("params", ssp_file, "--component", "pump")
    assert code == 6 and "no such component" in err


def test_params_tags_derived_values_with_their_derivation():
    import json
    real = ROOT / "build" / "antenna_servo.ssp"
    code, out, err = run_cli("params", real, "--parameter-set", "el", "--component", "amplifier",
                             "--format", "json")
    assert code == 0, err
    el = {r["name"]: r for r in json.loads(out)}
    # EL gain: the paper's AZ 7.61 scaled by the formula's EL/AZ ratio (the formula: 7.683)
    gain = el["comp_gain"]
    assert gain["value"] == pytest.approx(7.770) and gain["tag"] == "derived"
    assert "7.61" in gain["description"] and "7.683" in gain["description"]
    assert el["tach_pole"]["value"] == 1163 and el["tach_pole"]["tag"] == "derived"
    assert "7.847" in el["tach_pole"]["description"]
    assert el["comp_pole_2"]["value"] == 84.01 and el["comp_pole_2"]["tag"] == "paper"
    assert el["k_c"]["tag"] == "derived" and el["limiter_gain"]["tag"] == "paper"
    # the AZ set's values for the same parameters are read from the paper (Fig. 3)
    code, out, _ = run_cli("params", real, "--parameter-set", "az", "--component", "amplifier",
                           "--format", "json")
    az = {r["name"]: r for r in json.loads(out)}
    assert az["comp_gain"]["tag"] == "paper" and az["tach_pole"]["tag"] == "paper"
    code, out, _ = run_cli("params", real, "--parameter-set", "dss14", "--component", "motor")
    line = next(l for l in out.splitlines() if l.startswith("motor.bias_torque"))
    assert "[derived]" in line and "150 psi x V/12" in line
    line = next(l for l in out.splitlines() if l.startswith("motor.leakage"))
    assert "[derived]" in line


def test_parameter_values_with_units_are_converted_or_refused(ssp_file):
    s = servo_system.load(ssp_file, parameters={"motor.coulomb_friction": "81.3 N*m"})
    assert s.parameters["motor"]["coulomb_friction"] == pytest.approx(81.3 / 1.3558179483314004,
                                                                      rel=1e-12)
    code, _, err = run_cli("plan", ssp_file, "--parameter", "motor.coulomb_friction=3 psi")
    assert code == 7 and "cannot be converted" in err


def test_compare_reports_the_differences_of_a_swapped_valve(ssp_file, tmp_path):
    base, swapped = tmp_path / "base.csv", tmp_path / "swapped.csv"
    common = ["run", ssp_file, "--parameter-set", "az", "--stop-time", "6", "--input",
              "position_command=step:3counts@0", "--quiet"]
    assert run_cli(*common, "--csv", base)[0] == 0
    variant = ROOT / "build" / "fmus" / "variants" / "valve_measured.fmu"
    assert run_cli(*common, "--csv", swapped, "--swap", f"valve={variant}")[0] == 0
    png = tmp_path / "cmp.png"
    code, out, err = run_cli("compare", base, swapped, "--signal", "motor.pressure",
                             "--signal", "valve.flow", "--plot", png)
    assert code == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG" and "swapped (az, valve=" in out
    # the reported largest difference equals one computed here from the two CSVs
    a, b = (np.loadtxt(f, delimiter=",", skiprows=1) for f in (base, swapped))
    header = base.read_text().splitlines()[0].split(",")
    j = header.index("motor.pressure [psi]")
    expected = np.max(np.abs(b[:, j] - a[:, j]))
    line = next(l for l in out.splitlines() if l.strip().startswith("motor.pressure") and "psi" in l)
    assert float(line.split()[-4]) == pytest.approx(expected, rel=1e-3) and expected > 1.0
    # by default: the system outputs first (named in the sidecars), pressure first, no 0/1 flag
    code, out, err = run_cli("compare", base, swapped)
    assert code == 0, err
    shown = [l.split()[0] for l in out.splitlines() if "swapped (" in l and "|" not in l][:4]
    assert shown[0] == "motor.pressure" and "motor.stuck" not in shown, out
    # a result against itself differs nowhere; an unknown column is refused
    code, out, _ = run_cli("compare", base, base, "--signal", "motor.pressure")
    line = next(l for l in out.splitlines() if l.strip().startswith("motor.pressure") and "psi" in l)
    assert float(line.split()[-4]) == 0.0
    code, _, err = run_cli("compare", base, swapped, "--signal", "motor.nope")
    assert code == 6 and "not a column" in err
