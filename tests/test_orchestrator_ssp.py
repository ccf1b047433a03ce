"""Reading SSP packages: schema validation, safe unzip, references, units, parameters."""
import zipfile

import pytest

from antenna_servo import orchestrator
from antenna_servo.orchestrator import errors
from antenna_servo.fmi.archive import safe_extract
from antenna_servo.fmus.blocks import NAMES
from fmus_for_tests.fixtures import package, ssp_file, system, FMU_DIR  # noqa: F401
from fmus_for_tests.ssp_text import (CONNECTIONS, CONNECTORS, ssd_text, ssv_text, write_package,
                                     zip_package)


def _pkg(tmp_path, **kw):
    extra = kw.pop("extra_files", None)
    az = kw.pop("az", None)
    return write_package(tmp_path / "p", FMU_DIR, ssd=ssd_text(**kw), az=az, extra_files=extra)


def test_reads_the_package_and_its_parts(system):
    assert system.name == "antenna_servo"
    assert system.components == list(NAMES)
    assert len(system.links) == 10            # 8 internal + 2 from system inputs
    assert set(system.system_outputs) == {"pressure", "axis_rate", "valve_current", "rate_command",
                                          "encoder_angle"}
    assert system.spec.stop_time == 40.0
    assert system.parameters["motor"]["inertia"] == 1.0
    assert system.order.index("controller") < system.order.index("dac") < system.order.index("amplifier")
    assert system.algebraic_loop is None


def test_folder_zip_and_bare_ssd_give_the_same_system(package, ssp_file):
    a = orchestrator.load(package)
    b = orchestrator.load(ssp_file)
    c = orchestrator.load(package / "SystemStructure.ssd")
    assert a.parameters == b.parameters == c.parameters
    assert [l.label for l in a.links] == [l.label for l in b.links] == [l.label for l in c.links]


def test_selected_parameter_set_replaces_the_default_binding(ssp_file):
    el = orchestrator.load(ssp_file, parameter_set="el")
    assert el.parameters["motor"]["inertia"] == 0.664
    assert el.parameters["structure"]["gear_stiffness"] == 3.0759e11


def test_unknown_parameter_set_lists_the_available_ones(ssp_file):
    with pytest.raises(errors.UnknownReferenceError, match=r"no parameter set 'xx' \(available: .*az.*el"):
        orchestrator.load(ssp_file, parameter_set="xx")


def test_constraint_follows_the_applied_parameter(tmp_path):
    # sample_period given in ms in the .ssv: converted, and it moves the controller's step
    pkg = _pkg(tmp_path, az={"controller.sample_period": (100.0, "ms")})
    sysm = orchestrator.load(pkg)
    assert sysm.parameters["controller"]["sample_period"] == pytest.approx(0.1)
    assert sysm.plan(hold="zoh").blocks["controller"].factor == 100
    assert sysm.plan().blocks["controller"].factor == 40        # the plant at 2.5 ms (soh)


def test_component_level_and_inline_bindings_apply_with_system_level_last(tmp_path):
    pkg = _pkg(tmp_path, component_bindings={"motor": {"inertia": 2.0, "leakage": 0.002}},
               inline_parameters={"valve.flow_gain": 40.0})
    sysm = orchestrator.load(pkg)
    assert sysm.parameters["motor"]["inertia"] == 1.0       # az.ssv (system level) overrides
    assert sysm.parameters["motor"]["leakage"] == 0.002
    assert sysm.parameters["valve"]["flow_gain"] == 40.0


def test_schema_violation_is_reported_with_the_file(tmp_path):
    pkg = _pkg(tmp_path)
    ssd = pkg / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('kind="input"', 'kind="sideways"', 1))
    with pytest.raises(errors.CorruptFileError, match=r"SystemStructure.ssd: fails the SSP 1.0 schema"):
        orchestrator.load(pkg)


def test_malformed_xml(tmp_path):
    pkg = _pkg(tmp_path)
    (pkg / "resources" / "az.ssv").write_text("<ssv:ParameterSet")
    with pytest.raises(errors.CorruptFileError, match=r"az.ssv: not well-formed XML"):
        orchestrator.load(pkg)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(errors.FileMissingError, match="nothere.ssp: file not found"):
        orchestrator.load(tmp_path / "nothere.ssp")
    bad = tmp_path / "bad.ssp"
    bad.write_bytes(b"PK\x03\x04 this is not a zip")
    with pytest.raises(errors.CorruptFileError, match="bad.ssp: not a valid zip"):
        orchestrator.load(bad)
    pkg = _pkg(tmp_path, sources={"valve": "resources/missing.fmu"})
    with pytest.raises(errors.FileMissingError, match=r"component 'valve' source .*missing.fmu: file not found"):
        orchestrator.load(pkg)


def test_corrupt_fmu(tmp_path):
    pkg = _pkg(tmp_path)
    (pkg / "resources" / "dac.fmu").write_bytes(b"garbage")
    with pytest.raises(errors.CorruptFileError, match=r"dac.fmu: not a valid zip"):
        orchestrator.load(pkg)


def test_zip_entry_escaping_the_folder_is_refused(tmp_path, package):
    evil = zip_package(package, tmp_path / "evil.ssp", extra_entries={"../escape.txt": b"x"})
    with pytest.raises(errors.UnsafeArchiveError, match=r"evil.ssp: zip entry '../escape.txt' would escape"):
        orchestrator.load(evil)
    assert not (tmp_path / "escape.txt").exists()
    absolute = tmp_path / "abs.zip"
    with zipfile.ZipFile(absolute, "w") as z:
        z.writestr("/etc/owned", b"x")
    with pytest.raises(errors.UnsafeArchiveError):
        safe_extract(absolute, tmp_path / "out")


def test_unknown_connector_in_a_connection(tmp_path):
    conns = CONNECTIONS + [("valve", "pressure_out", "motor", "flow")]
    with pytest.raises(errors.UnknownReferenceError, match=r"component 'valve' has no connector 'pressure_out'"):
        orchestrator.load(_pkg(tmp_path, connections=conns))


def test_connector_not_in_the_fmu(tmp_path):
    conn = {k: list(v) for k, v in CONNECTORS.items()}
    conn["valve"].append(("torque", "output", "ft.lbf"))
    with pytest.raises(errors.MismatchError, match=r"component 'valve' .*connector 'torque': no such variable"):
        orchestrator.load(_pkg(tmp_path, connectors=conn))


def test_unit_mismatch_without_a_transformation_is_an_error(tmp_path):
    conn = {k: list(v) for k, v in CONNECTORS.items()}
    sysc = [("position_command", "input", "deg"), ("disturbance_torque", "input", "ft.lbf"),
            ("pressure", "output", "psi")]
    conns = [c for c in CONNECTIONS if c[3] != "axis_rate" and c[0] is not None or c[1] in
             ("position_command", "disturbance_torque")]
    conns = [c for c in conns if c[3] in [s[0] for s in sysc] or c[2] is not None]
    with pytest.raises(errors.MismatchError, match=r"position_command -> controller.position_command: unit "
                                                    r"deg -> rad; add an ssc:LinearTransformation factor=0.01745"):
        orchestrator.load(_pkg(tmp_path, connectors=conn, connections=conns, system_connectors=sysc))
    # with the transformation the connection is accepted and carries the factor
    pkg = _pkg(tmp_path / "ok", connectors=conn, connections=conns, system_connectors=sysc,
               transformations={(None, "position_command", "controller", "position_command"):
                                (0.017453292519943295, 0.0)})
    sysm = orchestrator.load(pkg)
    (link,) = [l for l in sysm.links if l.dst_var == "position_command"]
    assert link.factor == pytest.approx(0.017453292519943295)


def test_parameter_that_does_not_exist(tmp_path):
    with pytest.raises(errors.UnknownReferenceError,
                       match=r"az.ssv: parameter 'motor.viscosity': component 'motor' \(motor.fmu\) has no variable"):
        orchestrator.load(_pkg(tmp_path, az={"motor.viscosity": 1.0}))
    with pytest.raises(errors.UnknownReferenceError, match=r"parameter 'pump.inertia': no component 'pump'"):
        orchestrator.load(_pkg(tmp_path / "b", az={"pump.inertia": 1.0}))


def test_parameter_type_and_causality_mismatch(tmp_path):
    with pytest.raises(errors.MismatchError, match=r"parameter 'dac.bits': value of type Real for a Integer"):
        orchestrator.load(_pkg(tmp_path, az={"dac.bits": 12.0}))
    with pytest.raises(errors.MismatchError, match=r"parameter 'motor.pressure': the variable's causality is output"):
        orchestrator.load(_pkg(tmp_path / "b", az={"motor.pressure": 1.0}))


def test_type_mismatch_between_ssd_and_fmu(tmp_path):
    text = ssd_text().replace('<ssd:Connector name="voltage" kind="output"><ssc:Real unit="V"/>',
                              '<ssd:Connector name="voltage" kind="output"><ssc:Integer/>')
    pkg = write_package(tmp_path / "p", FMU_DIR, ssd=text)
    with pytest.raises(errors.MismatchError, match=r"connector 'voltage': type Integer but the FMU's is Real"):
        orchestrator.load(pkg)


def test_algebraic_loop_is_reported_by_name(tmp_path):
    conns = [c for c in CONNECTIONS if c[3] != "position_command"] + \
        [("dac", "voltage", "controller", "position_command")]
    pkg = _pkg(tmp_path, connections=conns,
               transformations={("dac", "voltage", "controller", "position_command"): (1e-6, 0.0)})
    sysm = orchestrator.load(pkg)
    assert sysm.algebraic_loop is not None
    with pytest.raises(errors.AlgebraicLoopError,
                       match=r"controller.rate_command -> dac.rate_command -> dac.voltage "
                             r"-> controller.position_command -> controller.rate_command"):
        sysm.run(stop_time=0.1)
    # Jacobi breaks the loop with its one-step delay
    r = sysm.run(stop_time=0.1, algorithm="jacobi")
    assert r.complete
