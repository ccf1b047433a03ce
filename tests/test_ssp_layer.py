"""The general SSP layer (antenna_servo/ssp): one reader and one writer for SSP 1.0 and 2.0.
A system spec written (ssp.write.system_description) and read back (ssp.read.read_system) is
the same spec, in both versions; each file is valid against its version's schemas; FMI 3.0
types survive SSP 2.0 and are refused by SSP 1.0; a file's version picks its schema."""
from pathlib import Path

import pytest

from antenna_servo import orchestrator
from antenna_servo.fmi.model_description import read_fmu
from antenna_servo.fmi.units import make_unit
from antenna_servo.ssp import read, schema, write
from antenna_servo.ssp.model import (Binding, ComponentSpec, Connection, Connector,
                                     ParameterValue, SystemSpec, Transformation)
from fmi3_fmus.build import build_all as build_fmi3
from foreign_fmus.build import build_all as build_fmi2


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return {**build_fmi2(tmp_path_factory.mktemp("fmi2")), **build_fmi3(tmp_path_factory.mktemp("fmi3"))}


def _component(name, fmu, version, bindings=(), step=None):
    """A ComponentSpec with a connector per input and output of the FMU, typed as the FMU
    declares (SSP 2.0 writes FMI 3.0 types under their own names)."""
    info = read_fmu(fmu)
    cons = {v.name: Connector(v.name, v.causality, v.type, v.unit,
                              v.fmi_type if version == "2.0" else v.type)
            for v in info.variables.values() if v.causality in ("input", "output")}
    return ComponentSpec(name, Path(fmu).resolve(), cons, bindings=list(bindings),
                         step_constraint=None if step is None else
                         ("continuous", step, "osp:StepSizeHint in the SSD"))


def _spec(folder, version, components, connections):
    spec = SystemSpec("roundtrip", folder / "SystemStructure.ssd", start_time=0.0, stop_time=2.5,
                      base_step=0.01)
    spec.components = {c.name: c for c in components}
    spec.connectors = {"cmd": Connector("cmd", "input", "Real", "V", "Float64" if version == "2.0"
                                        else "Real")}
    spec.connections = connections
    spec.units.add(make_unit("V", kg=1, m=2, s=-3, A=-1), "test")
    spec.units.add(make_unit("deg/s", 0.017453292519943295, rad=1, s=-1), "test")
    spec.bindings = [Binding(None, None, [ParameterValue("g.a", "Real", 2.5, None, "",
                                                         "the gain [assumed]", "Real")])]
    return spec


def _view(spec):
    """What a spec says, without where it was read from."""
    return {"name": spec.name, "connectors": spec.connectors, "units": spec.units.units,
            "times": (spec.start_time, spec.stop_time, spec.base_step),
            "connections": spec.connections,
            "bindings": [[(v.name, v.type, v.value, v.unit, v.description, v.ssp_type)
                          for v in b.values] for b in spec.bindings],
            "components": {n: (c.source, c.connectors, c.implementation, c.step_constraint,
                               [[(v.name, v.type, v.value, v.unit, v.ssp_type) for v in b.values]
                                for b in c.bindings])
                           for n, c in spec.components.items()}}


def _roundtrip(tmp_path, spec, version):
    data = write.system_description(spec, tmp_path, version)
    schema.validate(data, "ssd", label=f"SSP {version}", version=version)
    (tmp_path / "SystemStructure.ssd").write_bytes(data)
    back = read.read_system(tmp_path / "SystemStructure.ssd")
    assert _view(back) == _view(spec)
    return back


def test_ssp_1_0_write_then_read(tmp_path, fmus):
    comps = [_component("g", fmus["gain"], "1.0", step=0.02),
             _component("int", fmus["integrator"], "1.0",
                        [Binding("int", None, [ParameterValue("x0", "Real", -1.5, None, "", "",
                                                              "Real")])])]
    conns = [Connection(None, "cmd", "g", "u", Transformation(2.0, 0.25)),
             Connection("g", "y", "int", "u")]
    back = _roundtrip(tmp_path, _spec(tmp_path, "1.0", comps, conns), "1.0")
    assert read.parse_xml(back.ssd_file, "ssd").get("version") == "1.0"


def test_ssp_2_0_write_then_read_keeps_fmi3_types_and_runs(tmp_path, fmus):
    comps = [_component("src", fmus["source"], "2.0"), _component("g", fmus["gain"], "2.0"),
             _component("g32", fmus["gain32"], "2.0",
                        [Binding("g32", None, [ParameterValue("k", "Float32", 3.0, None, "", "",
                                                              "Float32")])]),
             _component("lag", fmus["lag"], "2.0", step=0.01)]
    conns = [Connection("src", "y", "g", "u"), Connection("src", "count", "g", "mode"),
             Connection("src", "y32", "g32", "u32", Transformation(2.0, 0.5)),
             Connection(None, "cmd", "lag", "u")]
    spec = _spec(tmp_path, "2.0", comps, conns)
    back = _roundtrip(tmp_path, spec, "2.0")
    src = back.components["src"].connectors
    assert (src["y"].type, src["y"].ssp_type) == ("Real", "Float64")
    assert (src["count"].type, src["count"].ssp_type) == ("Integer", "Int32")
    assert back.components["g"].connectors["mode"].ssp_type == "Integer"     # FMI 2.0: kept
    # the package the writer wrote runs in the master
    r = orchestrator.load(tmp_path).run(inputs={"cmd": "const:1"}, output_interval=0.5)
    assert r["g32.y32"][0] == pytest.approx(3.0 * (2.0 * 0.0 + 0.5))
    # SSP 1.0 has no name for a Float32: the writer says which, rather than write a wrong file
    with pytest.raises(ValueError, match="an FMI Float32 variable has no SSP 1.0 type"):
        write.system_description(spec, tmp_path, "1.0")


def test_the_version_picks_the_schema(tmp_path, fmus):
    spec = _spec(tmp_path, "2.0", [_component("src", fmus["source"], "2.0")], [])
    text = write.system_description(spec, tmp_path, "2.0").decode()
    ssd = tmp_path / "SystemStructure.ssd"
    ssd.write_text(text.replace('version="2.0"', 'version="1.0"', 1))
    with pytest.raises(read.CorruptFileError, match=r"SystemStructure.ssd: fails the SSP 1.0 "
                       r"schema at .*Float64"):
        read.read_system(ssd)
    ssd.write_text(text.replace('version="2.0"', 'version="3.0"', 1))
    with pytest.raises(read.CorruptFileError, match=r"version='3.0'; an SSP file is version "
                       r"1.0 or 2.0"):
        read.read_system(ssd)
