"""The servo as an SSP 2.0 package (build/antenna_servo_ssp2.ssp, `make ssp`): the same
components and parameter sets as the SSP 1.0 package, every file valid against the SSP 2.0
schemas, each component's types those of its FMU's FMI version; the master runs it as it runs
the SSP 1.0 one; and how far third-party hosts go with SSP 2.0, measured:
* fmpy 0.3.32 (fmpy.ssp) refuses it at the root: its SSP 1.0 schema's version pattern;
* ecos 0.7.2 refuses it at the root ("Unsupported SSP version: '2.0'!"), and runs the same
  file once its version says 1.0, and loads FMI 3.0 FMUs (ssc:Float64 connectors) that way;
* libcosim 0.11.2 does not look at the version and runs it as the SSP 1.0 package."""
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

from antenna_servo import orchestrator
from antenna_servo.servo import system as servo
from antenna_servo.fmi.model_description import read_fmu
from antenna_servo.servo_package import build
from antenna_servo.servo_package.topology import COMPONENTS, PARAMETER_SETS
from antenna_servo.ssp import read, schema
from fmi3_fmus.build import build_all as build_fmi3
from foreign_fmus.systems import package, ssd

ROOT = Path(__file__).resolve().parents[1]
SSP1 = ROOT / "build" / "antenna_servo.ssp"
STEP = "controller.position_command=1.7976337358034857e-05"
ECOS = '''
import sys
from antenna_servo.servo_package.engines import import_ecospy
e = import_ecospy()
e.EcosLib.set_log_level("err")
try:
    sim = e.EcosSimulation(ssp_path=sys.argv[1], step_size=0.1)
except Exception as exc:
    print("refused:", exc)
    sys.exit(3)
sim.init()
sim.step(10)
print(repr(sim.get_time()), repr(sim.get_real("lag::y")))
sim.terminate()
sim.free()
'''


@pytest.fixture(scope="module")
def ssp2(tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp2") / "antenna_servo_ssp2.ssp"
    assert build.main(["--ssp", "2.0", "--fmus", str(ROOT / "build" / "fmus"), "--out", str(out)]) == 0
    folder = out.parent / "x"
    zipfile.ZipFile(out).extractall(folder)
    return out, folder


def _engine(engine, pkg, csv):
    return subprocess.Popen([sys.executable, "-X", "faulthandler", "-m",
                             "antenna_servo.servo_package.engines", engine, str(pkg), "--set", "az",
                             "--stop-time", "0.5", "--input", STEP, "--csv", str(csv)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_the_ssp2_package_is_valid_and_typed_by_each_fmus_version(ssp2):
    out, folder = ssp2
    names = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    with zipfile.ZipFile(SSP1) as z:
        assert names == sorted(z.namelist())          # the same files as the SSP 1.0 package
    for f in folder.rglob("*.ss[dv]"):
        schema.validate(f, f.suffix[1:], version="2.0")
        assert read.parse_xml(f, f.suffix[1:]).get("version") == "2.0"
    spec = read.read_system(out)
    for name in COMPONENTS:
        info = read_fmu(spec.components[name].source)
        for c in spec.components[name].connectors.values():
            assert c.ssp_type == info.variables[c.name].fmi_type, (name, c.name)
    # the same parameter sets, value for value
    one = read.read_system(SSP1)
    for name in PARAMETER_SETS:
        a = read.read_ssv(one.parameter_sets[name])
        b = read.read_ssv(spec.parameter_sets[name])
        assert [(v.name, v.type, v.value, v.unit) for v in a] == \
            [(v.name, v.type, v.value, v.unit) for v in b]


def test_the_master_runs_the_ssp2_package_as_the_ssp1_one(ssp2):
    for pset in ("az", "el"):
        runs = [servo.load(p, parameter_set=pset).run(
            stop_time=2.0, inputs={"position_command": "step:3counts@0"}, output_interval=0.01)
            for p in (SSP1, ssp2[0])]
        assert runs[0].columns == runs[1].columns
        assert len(runs[0].time) == 201 and np.array_equal(runs[0].data, runs[1].data), pset


def test_the_ssp2_package_of_the_fmi3_edition_runs_as_the_fmi2_one(tmp_path):
    """What `make ssp` builds as build/antenna_servo_ssp2.ssp: the FMI 3.0 editions (build/fmus3)
    in SSP 2.0, their connectors typed Float64/Int32/Boolean, giving the SSP 1.0 package's
    numbers bit for bit."""
    out = tmp_path / "antenna_servo_ssp2.ssp"
    assert build.main(["--ssp", "2.0", "--fmus", str(ROOT / "build" / "fmus3"), "--out", str(out)]) == 0
    spec = read.read_system(out)
    types = set()
    for name in COMPONENTS:
        info = read_fmu(spec.components[name].source)
        assert info.fmi_version == "3.0", name
        types |= {c.ssp_type for c in spec.components[name].connectors.values()}
    assert {"Float64", "Int32", "Boolean"} <= types and not types & {"Real", "Integer"}, types
    runs = [servo.load(p, parameter_set="az").run(
        stop_time=2.0, inputs={"position_command": "step:3counts@0"}, output_interval=0.01)
        for p in (SSP1, out)]
    assert runs[0].columns == runs[1].columns
    assert len(runs[0].time) == 201 and np.array_equal(runs[0].data, runs[1].data)


def test_ssp1_takes_only_fmi2_components(tmp_path):
    folder = tmp_path / "fmus"
    shutil.copytree(ROOT / "build" / "fmus", folder)
    fmi3 = build_fmi3(tmp_path / "fmi3")
    shutil.copy(fmi3["lag"], folder / "dac.fmu")
    with pytest.raises(ValueError, match=r"SSP 1.0 takes FMI 2.0 FMUs; dac \(FMI 3.0\): build "
                       r"the SSP 2.0 package"):
        build.package_files(folder, "1.0")


def test_how_far_fmpy_ecos_and_libcosim_go_with_ssp2(ssp2, tmp_path):
    out, folder = ssp2
    variant = folder / "resources" / "engines" / "az" / "SystemStructure.ssd"
    as_one = tmp_path / "as_one"          # the SSP 2.0 engine variant, its version set to 1.0
    shutil.copytree(folder, as_one)
    f = as_one / "resources" / "engines" / "az" / "SystemStructure.ssd"
    f.write_text(variant.read_text().replace('version="2.0"', 'version="1.0"'))
    jobs = {"ecos2": _engine("ecos", out, tmp_path / "e2.csv"),
            "ecos1": _engine("ecos", SSP1, tmp_path / "e1.csv"),
            "ecos2as1": _engine("ecos", as_one, tmp_path / "e21.csv"),
            "libcosim2": _engine("libcosim", out, tmp_path / "l2.csv"),
            "libcosim1": _engine("libcosim", SSP1, tmp_path / "l1.csv")}
    # fmpy: the SSD's version, and with validate=False the parameter set's, fail its pattern
    for validate, what in ((True, "SystemStructureDescription"), (False, "ParameterSet")):
        with pytest.raises(Exception, match=rf"{what}', attribute 'version'.*The value '2.0' is "
                           r"not accepted by the pattern"):
            read_ssd(str(out), validate=validate)
    done = {k: p.communicate(timeout=300) + (p.returncode,) for k, p in jobs.items()}
    assert done["ecos2"][2] != 0 and "Unsupported SSP version: '2.0'!" in done["ecos2"][1]
    for k in ("ecos1", "ecos2as1", "libcosim1", "libcosim2"):
        assert done[k][2] == 0, (k, done[k][1][-500:])
    for a, b in (("e1", "e21"), ("l1", "l2")):
        assert (tmp_path / f"{a}.csv").read_text() == (tmp_path / f"{b}.csv").read_text()


def test_ecos_runs_fmi3_fmus_from_an_ssd_that_says_1_0(tmp_path):
    """ecos 0.7.2 loads FMI 3.0 FMUs and ssc:Float64 connectors, but only from an SSD whose
    version is 1.0; it gives what the master gives (source -> lag, exact for a held input)."""
    fmus = build_fmi3(tmp_path / "fmus")
    comps = {"src": ("resources/source.fmu", [("y", "output", "Float64")]),
             "lag": ("resources/lag.fmu", [("u", "input", "Float64"), ("y", "output", "Float64")])}
    out = {}
    for version in ("2.0", "1.0"):
        pkg = package(tmp_path / version, ssd(comps, [("src", "y", "lag", "u")], version=version,
                                             base_step=0.1, stop_time=1.0),
                      [fmus["source"], fmus["lag"]])
        p = subprocess.run([sys.executable, "-c", ECOS, str(pkg)], cwd=ROOT, capture_output=True,
                           text=True, timeout=120)
        out[version] = (p.returncode, p.stdout.strip().splitlines()[-1:])
    assert out["2.0"] == (3, ["refused: Unsupported SSP version: '2.0'!"])
    assert out["1.0"][0] == 0
    t, y = map(float, out["1.0"][1][0].split())
    # the master reads the valid SSP 2.0 file (the 1.0 one breaks the SSP 1.0 schema: Float64)
    r = orchestrator.load(tmp_path / "2.0").run(output_interval=0.1)
    # ecos's clock adds the step (t = 0.9999999999999999), the master's counts exact ticks:
    # the source's sin(t) and so the lag differ in the last bit or two, nothing more
    assert t == pytest.approx(1.0, abs=1e-15) and y == pytest.approx(r["lag.y"][-1], rel=1e-15)
