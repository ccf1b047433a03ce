"""pytest fixtures for the orchestrator tests: test packages and purpose-built FMUs."""
import re
import shutil
import sys
from pathlib import Path

import pytest

from antenna_servo.fmus.blocks import NAMES

from .ssp_text import write_package, zip_package

ROOT = Path(__file__).resolve().parents[2]
FMU_DIR = ROOT / "build" / "fmus"
HERE = Path(__file__).resolve().parent


def _need_fmus():
    missing = [b for b in NAMES if not (FMU_DIR / f"{b}.fmu").exists()]
    if missing:
        pytest.fail(f"FMUs not built: {missing}; run `make fmus`")


@pytest.fixture(scope="session")
def package(tmp_path_factory):
    """An unpacked test package (SystemStructure.ssd, resources/*.fmu, az.ssv, el.ssv)."""
    _need_fmus()
    return write_package(tmp_path_factory.mktemp("pkg") / "pkg", FMU_DIR)


@pytest.fixture(scope="session")
def ssp_file(package, tmp_path_factory):
    return zip_package(package, tmp_path_factory.mktemp("ssp") / "antenna_servo.ssp")


@pytest.fixture(scope="session")
def system(ssp_file):
    from antenna_servo import orchestrator
    from antenna_servo.servo import system as servo_system
    return servo_system.load(ssp_file, parameter_set="az")


def build_test_fmu(script, out_file, prefix, modules=()):
    """Build with fmus/build.py in a separate process: pythonfmu's builder imports the
    script, which must not leave a module of that name in the test process."""
    code = ("import sys, json; from antenna_servo.fmus.build import build_fmu; a = json.loads(sys.argv[1]); "
            "build_fmu(a['script'], a['modules'], a['out'], a['prefix'])")
    import json
    import subprocess
    args = json.dumps({"script": str(script), "modules": [str(m) for m in modules],
                       "out": str(out_file), "prefix": prefix})
    subprocess.run([sys.executable, "-c", code, args], cwd=ROOT, check=True, capture_output=True)
    return Path(out_file)


@pytest.fixture(scope="session")
def nan_source_fmu(tmp_path_factory):
    return build_test_fmu(HERE / "nan_source.py", tmp_path_factory.mktemp("nan") / "nan_source.fmu",
                          "nan_source")


def source_package(folder, fmu, mode, transformation=(1.0, 0.0)):
    """An unpacked package in `folder`: the nan_source test FMU `fmu` (its `mode`, going bad at
    t = 0.5 s) driving the built valve's current through `transformation` (factor, offset)."""
    from .ssp_text import CONNECTORS, ssd_text
    pkg = write_package(Path(folder), FMU_DIR)
    (pkg / "resources" / "nan_source.fmu").write_bytes(Path(fmu).read_bytes())
    (pkg / "SystemStructure.ssd").write_text(ssd_text(
        blocks=("source", "valve"), connectors={"source": [("current", "output", None)],
                                                "valve": CONNECTORS["valve"]},
        connections=[("source", "current", "valve", "valve_current")], system_connectors=[],
        sources={"source": "resources/nan_source.fmu"}, binding=None,
        transformations={("source", "current", "valve", "valve_current"): transformation},
        inline_parameters={"source.mode": float(mode), "source.fail_time": 0.5}))
    return pkg


def valve_variant(folder, name, rename_output=None, flow_gain=None, unit=None):
    """Build a copy of the valve FMU under module names of its own (`name`, `name`_flow),
    optionally with an output renamed, another default flow gain, or another input unit."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    src = ROOT / "antenna_servo" / "fmus" / "hydraulics"
    script = (src / "valve.py").read_text().replace("from valve_flow import", f"from {name}_flow import")
    physics = (src / "valve_flow.py").read_text()
    if rename_output:
        old, new = rename_output
        script = script.replace(f'self.output("{old}"', f'self.output("{new}"').replace(
            f"self.{old} =", f"self.{new} =")
    if flow_gain is not None:
        physics = re.sub(r'"flow_gain": [0-9.]+', f'"flow_gain": {flow_gain!r}', physics)
    if unit is not None:
        script = script.replace('self.input("valve_current", 0.0, "mA"', f'self.input("valve_current", 0.0, "{unit}"')
    (folder / f"{name}.py").write_text(script)
    (folder / f"{name}_flow.py").write_text(physics)
    return build_test_fmu(folder / f"{name}.py", folder / f"{name}.fmu", name, [folder / f"{name}_flow.py"])
