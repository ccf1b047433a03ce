"""fmi-sim 0.7.0 (Rust, `make fmi-sim`) runs every block in both editions: the FMI 3.0 FMU's
results equal the FMI 2.0 FMU's in fmi-sim, and both equal fmpy's, bit for bit.

fmi-sim 0.7.0 reads a modelDescription with its own strict parser (fmi-schema 0.8.0), which
departs from the FMI 3.0 schema in two places our FMUs meet: it spells BaseUnit's ampere and
kelvin exponents `a` and `k` (the standard: `A`, `K`), and it takes an Annotation as text only
(the standard allows elements: our step constraint is one).  fmi-sim is therefore given a copy
of each FMI 3.0 FMU whose modelDescription has exactly these two edits; binary, resources and
everything else are the FMU's own.  (fmpy validates the unedited one: test_fmi3_fmus.py.)
"""
import csv
import glob
import math
import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from conftest import BLOCKS, ROOT
H, STOP = 1e-3, 0.2
# a constant value on each input (in its unit), so that every block moves from rest
INPUTS = {"encoder_counts": 3.0, "position_command": 2e-5, "rate_command": 0.2,
          "rate_command_voltage": 2.0, "motor_rate": 5.0, "valve_current": 2.0,
          "flow": 10.0, "load_torque": 10.0, "disturbance_torque": 1e4}


@pytest.fixture(scope="module")
def fmi_sim():
    found = os.environ.get("FMI_SIM_BIN") or next(
        iter(sorted(glob.glob(str(ROOT / ".tools" / "fmi-sim-*" / "bin" / "fmi-sim")))), None) \
        or shutil.which("fmi-sim")
    if not found or not os.access(found, os.X_OK):
        pytest.fail("fmi-sim is not installed; run `make fmi-sim` (cargo, libclang)")
    return found


def for_fmi_sim(fmu, out):
    """A copy of an FMI 3.0 FMU with the two modelDescription edits fmi-sim 0.7.0 needs."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                text = re.sub(r'(<BaseUnit[^>]*?) ([AK])="',
                                  lambda m: f'{m[1]} {m[2].lower()}="', text)
                text = re.sub(r"\s*<Annotations>.*?</Annotations>", "", text, flags=re.S)
                data = text.encode()
            zout.writestr(info, data)
    return out


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]

    def value(text):
        return {"true": 1.0, "false": 0.0}.get(text, None) if text in ("true", "false") \
            else float(text)
    return {name: np.array([value(r[i]) for r in body]) for i, name in enumerate(header)}


def run_fmi_sim(fmi_sim, fmu, inputs, out):
    """fmi-sim's co-simulation of `fmu`, the inputs held at `inputs` from the start (as start
    values, not an input file: fmi-sim interpolates a file's columns with one rounding more);
    `fmi_sim` is its path, or a command list ending in it."""
    starts = [a for name, value in inputs.items() for a in ("--init-values", f"{name}={value!r}")]
    fmi_sim = [fmi_sim] if isinstance(fmi_sim, str) else list(fmi_sim)
    proc = subprocess.run([*fmi_sim, "--model", str(fmu), "-o", str(out), "co-simulation",
                           *starts, "--output-interval", repr(H), "-f", repr(STOP)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and out.exists(), f"{fmu}: {proc.stderr[-2000:]}"
    return read_csv(out)


@pytest.mark.parametrize("block", BLOCKS)
def test_fmi_sim_runs_both_editions_with_fmpys_results(fmi_sim, fmu_paths, fmu3_paths, block,
                                                       tmp_path):
    fmu2, fmu3 = fmu_paths[block], fmu3_paths[block]
    md = read_model_description(str(fmu2))
    inputs = {v.name: INPUTS[v.name] for v in md.modelVariables if v.causality == "input"}
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    run3 = run_fmi_sim(fmi_sim, for_fmi_sim(fmu3, tmp_path / f"{block}.fmu"), inputs,
                       tmp_path / "3.csv")
    run2 = run_fmi_sim(fmi_sim, fmu2, inputs, tmp_path / "2.csv")
    ref = simulate_fmu(str(fmu2), stop_time=STOP, step_size=H, output_interval=H,
                       start_values=inputs, output=outputs)
    assert len(run3["time"]) == len(run2["time"]) == len(ref) == round(STOP / H) + 1
    moved = 0
    for name in outputs:
        assert np.array_equal(run3[name], run2[name]), f"{block}.{name}: FMI 3.0 vs 2.0 in fmi-sim"
        assert np.array_equal(run2[name], ref[name].astype(float)), f"{block}.{name}: fmi-sim vs fmpy"
        moved += np.any(run3[name] != run3[name][0]) or run3[name][0] != 0.0
    assert moved, f"{block}: every output stayed at zero, the comparison says nothing"


def test_a_portable_fmi3_fmu_runs_in_fmi_sim_where_no_python_exists(fmi_sim, fmu3_paths, tmp_path):
    """`build --fmi 3 --portable`: the structure (it loads numpy) carries its runtime in
    binaries/x86_64-linux/python/; fmi-sim runs it in the sandbox without Python, and its
    results are the lean FMU's."""
    from antenna_servo.fmus.blocks import BLOCKS as DECLARED
    from antenna_servo.fmus.build import ROOT as FMUS_ROOT, build_fmu
    from sandbox import command

    block = DECLARED["structure"]
    portable = build_fmu(FMUS_ROOT / block.script, [FMUS_ROOT / m for m in block.modules],
                         tmp_path / "portable" / "structure.fmu", carry_runtime=True, fmi="3")
    with zipfile.ZipFile(portable) as z:
        assert "binaries/x86_64-linux/python/lib/libpython3.11.so.1.0" in z.namelist()
    inputs = {"motor_rate": INPUTS["motor_rate"], "disturbance_torque": INPUTS["disturbance_torque"]}
    sandboxed = [*command(), fmi_sim]
    alone = run_fmi_sim(sandboxed, for_fmi_sim(portable, tmp_path / "p.fmu"), inputs,
                        tmp_path / "p.csv")
    lean = run_fmi_sim([fmi_sim], for_fmi_sim(fmu3_paths["structure"], tmp_path / "l.fmu"),
                       inputs, tmp_path / "l.csv")
    # the sandbox is real: there the lean FMU finds no Python and fmi-sim cannot instantiate it
    refused = subprocess.run([*sandboxed, "--model", str(tmp_path / "l.fmu"), "co-simulation",
                              "-f", "0.01"], capture_output=True, text=True, timeout=120)
    assert refused.returncode != 0 and "instantiating" in refused.stderr
    assert set(alone) == set(lean)
    for name in lean:
        assert np.array_equal(alone[name], lean[name]), name
    assert np.any(lean["encoder_angle"] != 0.0)


def test_the_fmi3_layer_under_valgrind_in_fmi_sim_has_no_memory_error(fmi_sim, fmu3_paths,
                                                                       tmp_path):
    """fmi-sim, a host without Python, runs the FMI 3.0 valve under valgrind: the FMU starts
    its own interpreter (Python's debug allocator, as the C host's valgrind test does)."""
    if shutil.which("valgrind") is None:
        pytest.fail("valgrind is needed (Debian package valgrind)")
    supp = ROOT / "tests" / "native_host" / "valgrind.supp"
    fmu = for_fmi_sim(fmu3_paths["valve"], tmp_path / "valve.fmu")
    proc = subprocess.run(["env", "-i", "PYTHONMALLOC=malloc_debug", "valgrind", "-q",
                           f"--suppressions={supp}", "--error-exitcode=99", "--num-callers=30",
                           fmi_sim, "--model", str(fmu), "-o", str(tmp_path / "v.csv"),
                           "co-simulation", "--init-values", "valve_current=2.0",
                           "--output-interval", "0.001", "-f", "0.02"],
                          capture_output=True, text=True, timeout=900)
    report = "\n".join(line for line in proc.stderr.splitlines() if line.startswith("=="))
    assert proc.returncode == 0, report[-4000:] or proc.stderr[-3000:]
    rows = read_csv(tmp_path / "v.csv")
    # the valve's first-order response to 2 mA after 20 ms (K_V 38.3 in3/(s.mA), 5 ms lag)
    assert len(rows["flow"]) == 21
    assert rows["flow"][-1] == pytest.approx(38.3 * 2.0 * (1 - math.exp(-4.0)), rel=1e-12)
