"""The SSP package: structure, conventions, schema validity, parameter sets, reproducibility.

Expected values are written out here from the model spec and the system
conventions (not imported from ssp/), and the FMUs are read with fmpy's own
parser, so each check is against an independent statement of what must hold.
"""
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd

from antenna_servo.fmus.blocks import NAMES
from antenna_servo.servo_package import build
from antenna_servo.ssp import schema

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
BLOCKS = NAMES
CONNECTIONS = {
    ("controller", "rate_command", "dac", "rate_command"),
    ("dac", "voltage", "amplifier", "rate_command_voltage"),
    ("amplifier", "valve_current", "valve", "valve_current"),
    ("valve", "flow", "motor", "flow"),
    ("motor", "motor_rate", "amplifier", "motor_rate"),
    ("motor", "motor_rate", "structure", "motor_rate"),
    ("structure", "reaction_torque", "motor", "load_torque"),
    ("structure", "encoder_counts", "controller", "encoder_counts"),
}
SYSTEM_IN = {"position_command": ("controller", "position_command", "rad"),
             "disturbance_torque": ("structure", "disturbance_torque", "ft.lbf")}
SYSTEM_OUT = {"pressure": ("motor", "pressure", "psi"),
              "axis_rate": ("motor", "bullgear_rate", "rad/s"),
              "valve_current": ("amplifier", "valve_current", "mA"),
              "rate_command": ("controller", "rate_command", "deg/s"),
              "encoder_angle": ("structure", "encoder_angle", "rad")}

# Hill 1988 Table 1 (model-spec.md sections 3, 5, 6): the axis-specific values.
TABLE1 = {
    "az": {"motor.inertia": 1.00, "structure.gear_stiffness": 2.1654e11,
           "structure.bullgear_inertia": 1.4965e8,
           "structure.mode_stiffness": [2.238e9, 4.516e9, 3.651e9, 1.233e9, 0.564e9],
           "structure.mode_frequency_squared": [63.47, 69.09, 97.81, 189.0, 285.68],
           "structure.ira_coefficient": [0.1331, 0.2767, 0.1169, 0.0099, 0.0376],
           "structure.base_inertia": [2.105e8, 1.74e8],
           "structure.base_frequency_squared": [3.0936e4, 4.063e4]},
    "el": {"motor.inertia": 0.664, "structure.gear_stiffness": 3.0759e11,
           "structure.bullgear_inertia": 8.7989e7,
           "structure.mode_stiffness": [22.61e9, 6.564e9, 1.566e9, 3.406e9, 0.699e9],
           "structure.mode_frequency_squared": [218.77, 313.04, 411.12, 476.72, 656.85],
           "structure.ira_coefficient": [0.2939, 0.0977, 0.0266, 0.0309, 0.0050],
           "structure.base_inertia": [1.197e7, 1.098e8],
           "structure.base_frequency_squared": [4600.0, 1026.0]},
}
# The amplifier [paper]: Fig. 3 (the report's simulation set) for AZ; the appendix's
# formulas for EL (R_M = 7.847 kOhm: tachometer pole 1163 rad/s, gain 7.61 x 1.0325, PL1 = 84.01);
# the appendix's AZ values in az_appendix.
AMPLIFIER = {
    "az": {"amplifier.tach_pole": 464.0, "amplifier.comp_gain": 16 * 0.4494,
           "amplifier.comp_zero_2": 4.4, "amplifier.comp_pole_1": 0.24,
           "amplifier.comp_pole_2": 80.0, "amplifier.driver_gain": 1200.0,
           "amplifier.driver_pole": 300.0},
    "el": {"amplifier.tach_pole": 1163.0, "amplifier.comp_gain": 7.77,
           "amplifier.comp_zero_2": 4.47, "amplifier.comp_pole_1": 0.238,
           "amplifier.comp_pole_2": 84.01, "amplifier.driver_gain": 1217.0,
           "amplifier.driver_pole": 303.0},
    "az_appendix": {"amplifier.tach_pole": 1006.0, "amplifier.comp_gain": 7.61,
                    "amplifier.comp_zero_2": 4.47, "amplifier.comp_pole_1": 0.238,
                    "amplifier.comp_pole_2": 82.4, "amplifier.driver_gain": 1217.0,
                    "amplifier.driver_pole": 303.0},
}
# Same on both axes [paper]: spot checks that the sets are complete, not just axis values.
COMMON = {"motor.displacement": 1.528, "motor.compressibility": 0.00314,
          "motor.coulomb_friction": 44.57, "motor.static_friction": 53.48,
          "structure.gear_ratio": 28730.0, "structure.axis_damping": 2.13e8,
          "valve.flow_gain": 38.3, "dac.scale": 19.48, "controller.sample_period": 0.05}


def flat(table):
    out = {}
    for name, v in table.items():
        if isinstance(v, list):
            out.update({f"{name}[{i}]": x for i, x in enumerate(v, start=1)})
        else:
            out[name] = v
    return out


@pytest.fixture(scope="session")
def package(fmu_paths, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "antenna_servo.ssp"
    assert build.main(["--fmus", str(Path(fmu_paths["controller"]).parent), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def files(package):
    with zipfile.ZipFile(package) as z:
        return {n: z.read(n) for n in z.namelist()}


@pytest.fixture(scope="session")
def ssd(files):
    return ET.fromstring(files["SystemStructure.ssd"])


@pytest.fixture(scope="session")
def models(fmu_paths):
    return {b: read_model_description(str(p)) for b, p in fmu_paths.items()}


def ssv_values(data):
    root = ET.fromstring(data)
    out = {}
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS):
        t = p[0]
        out[p.get("name")] = (t.tag.split("}")[1], t.get("value"), t.get("unit"))
    return root, out


def test_layout(files):
    names = set(files)
    assert list(files)[0] == "SystemStructure.ssd"
    assert {f"resources/{b}.fmu" for b in BLOCKS} <= names
    assert {"resources/az.ssv", "resources/el.ssv"} <= names


def test_every_file_validates_against_the_ssp10_schemas(files):
    for name, data in files.items():
        if name.endswith(".ssd"):
            schema.validate(data, "ssd", label=name)
        elif name.endswith(".ssv"):
            schema.validate(data, "ssv", label=name)


@pytest.mark.parametrize("edit, element, reason", [
    (lambda s: s.replace(b'<ssd:Connector name="flow" kind="input">',
                         b'<ssd:Connector name="flow" kind="sideways">'), "Connector", "sideways"),
    (lambda s: s.replace(b'<ssd:DefaultExperiment startTime="0.0"',
                         b'<ssd:DefaultExperiment startTime="zero"'), "DefaultExperiment", "zero"),
    (lambda s: s.replace(b"<ssd:Elements>", b"<ssd:Elements><ssd:Gadget/>"), "Elements", "Gadget"),
])
def test_a_broken_ssd_fails_with_a_useful_message(files, edit, element, reason):
    broken = edit(files["SystemStructure.ssd"])
    assert broken != files["SystemStructure.ssd"]
    with pytest.raises(schema.ValidationError) as info:
        schema.validate(broken, "ssd", label="broken/SystemStructure.ssd")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("broken/SystemStructure.ssd: ")
    assert element in message and reason in message


def test_a_broken_ssv_fails_with_a_useful_message(files):
    broken = files["resources/el.ssv"].replace(b'value="0.664"', b'value="heavy"')
    with pytest.raises(schema.ValidationError, match=r"^el\.ssv: .*Real.*heavy"):
        schema.validate(broken, "ssv", label="el.ssv")


def test_not_well_formed_xml_is_reported_as_such():
    with pytest.raises(schema.ValidationError, match="^x.ssd: not well-formed XML"):
        schema.validate(b"<ssd:Syst", "ssd", label="x.ssd")


def test_fmpy_reads_the_package(package):
    doc = read_ssd(str(package))              # validates with lxml against fmpy's own XSDs
    system = doc.system
    assert system.name == "antenna_servo"
    assert [c.name for c in system.elements] == list(BLOCKS)
    assert {c.name for c in system.connectors} == set(SYSTEM_IN) | set(SYSTEM_OUT)
    [binding] = system.parameterBindings
    assert binding.source == "resources/az.ssv"
    names = {p.name for p in binding.parameterValues[0].parameters}
    assert "structure.mode_stiffness[1]" in names and "motor.inertia" in names


def test_components_declare_every_fmu_variable_with_kind_type_and_unit(ssd, models):
    comps = ssd.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [c.get("name") for c in comps] == list(BLOCKS)
    for comp in comps:
        name = comp.get("name")
        assert comp.get("source") == f"resources/{name}.fmu"
        assert comp.get("type") == "application/x-fmu-sharedlibrary"
        expected = {v.name: (v.causality, v.type, v.unit) for v in models[name].modelVariables
                    if v.causality in ("input", "output", "parameter")}
        got = {}
        for con in comp.findall("ssd:Connectors/ssd:Connector", NS):
            [t] = list(con)
            got[con.get("name")] = (con.get("kind"), t.tag.split("}")[1], t.get("unit"))
        assert got == expected, name


def test_connections_are_the_signal_chain_plus_system_io(ssd):
    pairs = set()
    system_links = {}
    for c in ssd.findall("ssd:System/ssd:Connections/ssd:Connection", NS):
        a, b = c.get("startElement"), c.get("endElement")
        if a and b:
            pairs.add((a, c.get("startConnector"), b, c.get("endConnector")))
        elif b:
            system_links[c.get("startConnector")] = (b, c.get("endConnector"))
        else:
            system_links[c.get("endConnector")] = (a, c.get("startConnector"))
    assert pairs == CONNECTIONS
    assert system_links == {k: v[:2] for k, v in {**SYSTEM_IN, **SYSTEM_OUT}.items()}
    kinds = {c.get("name"): (c.get("kind"), c[0].get("unit"))
             for c in ssd.findall("ssd:System/ssd:Connectors/ssd:Connector", NS)}
    assert kinds == {**{k: ("input", v[2]) for k, v in SYSTEM_IN.items()},
                     **{k: ("output", v[2]) for k, v in SYSTEM_OUT.items()}}


def test_units_are_declared_as_in_the_fmus(ssd, models):
    declared = {u.get("name"): dict(u.find("ssc:BaseUnit", NS).attrib)
                for u in ssd.findall("ssd:Units/ssc:Unit", NS)}
    used = {c[0].get("unit") for c in ssd.iter(f"{{{NS['ssd']}}}Connector") if c[0].get("unit")}
    assert used <= set(declared)
    for md in models.values():
        for unit in md.unitDefinitions:
            if unit.name not in used:
                continue
            b = unit.baseUnit
            expected = {k: getattr(b, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                        if getattr(b, k)}
            got = declared[unit.name]
            assert {k: int(v) for k, v in got.items() if k != "factor"} == expected, unit.name
            assert float(got.get("factor", 1.0)) == pytest.approx(b.factor, rel=1e-15), unit.name


def test_default_experiment_and_step_annotations(ssd, fmu_paths):
    exp = ssd.find("ssd:DefaultExperiment", NS)
    assert float(exp.get("startTime")) == 0.0 and float(exp.get("stopTime")) == 40.0
    algo = exp.find("ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']"
                    "/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(algo.get("baseStepSize")) == 0.001
    ours = exp.find("ssd:Annotations/ssc:Annotation[@type='org.antenna-servo.step-constraints']"
                    "/StepConstraint", NS)
    assert float(ours.get("baseStepSize")) == 0.001
    hints = {"controller": 0.05, "dac": None, "amplifier": 0.001, "valve": 0.001,
             "motor": 0.001, "structure": 0.001}
    for comp in ssd.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        name = comp.get("name")
        hint = comp.find("ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']"
                         "/osp:StepSizeHint", NS)
        assert (None if hint is None else float(hint.get("value"))) == hints[name]
        mirror = comp.find("ssd:Annotations/ssc:Annotation[@type='org.antenna-servo.step-constraints']"
                           "/StepConstraint", NS)
        with zipfile.ZipFile(fmu_paths[name]) as z:
            fmu_md = ET.fromstring(z.read("modelDescription.xml"))
        original = fmu_md.find("VendorAnnotations/Tool[@name='org.antenna-servo.step-constraints']"
                               "/StepConstraint")
        assert mirror.attrib == original.attrib


def test_the_ssd_carries_the_base_step_the_master_negotiates(fmu_paths):
    """One step rule: for a 0.05 s sample period and a 0.7 ms limit the largest step that
    divides the period and stays within the limit is 0.05/72 = 1/1440 s; the SSD's
    osp:FixedStepAlgorithm says so, and the master plans that step from the same FMUs."""
    import dataclasses
    from fractions import Fraction
    from antenna_servo.fmi.model_description import read_fmu
    from antenna_servo.fmi.steps import to_fraction
    from antenna_servo.servo_package import writer
    infos = {b: read_fmu(fmu_paths[b]) for b in BLOCKS}
    infos = {b: dataclasses.replace(i, constraint=dataclasses.replace(i.constraint, value=0.0007))
             if i.constraint.kind == "continuous" else i for b, i in infos.items()}
    root = ET.fromstring(writer.ssd(infos))
    algo = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/"
                     "osp:FixedStepAlgorithm", NS)
    assert to_fraction(float(algo.get("baseStepSize"))) == Fraction(1, 1440)
    assert writer.plan(infos).base == Fraction(1, 1440)


def test_the_block_registry_is_the_papers_signal_chain():
    from antenna_servo.fmus.blocks import BLOCKS as REGISTRY, CONTROLLER_GAINS
    # Hill 1988 Fig. 1, command to encoder
    assert NAMES == ("controller", "dac", "amplifier", "valve", "motor", "structure")
    fmus = Path(build.__file__).resolve().parents[1] / "fmus"
    for block in REGISTRY.values():
        assert all((fmus / f).is_file() for f in (block.script, *block.modules)), block
    assert CONTROLLER_GAINS in REGISTRY["controller"].modules


@pytest.mark.parametrize("axis", ["az", "el"])
def test_parameter_sets_hold_table1_and_every_parameter(files, models, axis):
    root, values = ssv_values(files[f"resources/{axis}.ssv"])
    assert root.get("name") == axis and root.get("version") == "1.0"
    for name, expected in {**flat(TABLE1[axis]), **COMMON, **AMPLIFIER[axis]}.items():
        kind, text, _ = values[name]
        assert kind == "Real" and float(text) == pytest.approx(expected, rel=1e-12), name
    every = {f"{b}.{v.name}": v for b, md in models.items() for v in md.modelVariables
             if v.causality == "parameter"}
    assert set(values) == set(every)
    for name, (kind, _, unit) in values.items():
        assert kind == every[name].type and unit == every[name].unit, name
    declared = {u.get("name") for u in root.findall("ssv:Units/ssc:Unit", NS)}
    assert {u for _, _, u in values.values() if u} <= declared


def test_az_and_el_differ_exactly_in_the_axis_specific_values(files):
    _, az = ssv_values(files["resources/az.ssv"])
    _, el = ssv_values(files["resources/el.ssv"])
    differ = {n for n in az if az[n] != el[n]}
    # ira_coefficient[4] is 0.0099 / 0.0309, all listed; modal values all differ
    assert differ == set(flat(TABLE1["az"])) | set(AMPLIFIER["az"])


@pytest.mark.parametrize("name, changed", [
    ("az_appendix", AMPLIFIER["az_appendix"]),
    ("fig9", {"amplifier.acceleration_clamp": 1e6, "amplifier.rate_clamp": 1e6,
              "amplifier.current_limit": 1e6}),
    ("dss14", {"motor.bias_torque": 150 * 1.528 / 12}),        # 150 psi x V / 12 [paper]
])
def test_named_cases_differ_from_az_in_exactly_their_own_values(files, name, changed):
    _, az = ssv_values(files["resources/az.ssv"])
    root, other = ssv_values(files[f"resources/{name}.ssv"])
    assert root.get("name") == name and set(other) == set(az)
    differ = {n for n in az if az[n] != other[n]}
    assert differ == set(changed)
    for n, v in changed.items():
        assert float(other[n][1]) == pytest.approx(v, rel=1e-12), n
    # fig9 keeps the PID equivalent and the linear valve the report ran
    assert float(other["controller.mode"][1]) == 0
    assert float(other["valve.hysteresis"][1]) == float(other["valve.deadband"][1]) == 0
    assert float(other["structure.axis_coulomb_friction"][1]) == 0


def test_az_set_equals_what_the_fmus_run_with_by_default(files, models):
    """Engines that skip the default binding still run AZ (measured, see docs/ssp.md)."""
    _, az = ssv_values(files["resources/az.ssv"])
    for b, md in models.items():
        for v in md.modelVariables:
            if v.causality == "parameter":
                assert float(az[f"{b}.{v.name}"][1]) == pytest.approx(float(v.start), rel=1e-15)


def test_ssds_refer_only_to_files_inside_the_package(files):
    for name, data in files.items():
        if not name.endswith(".ssd"):
            continue
        base = Path(name).parent
        for el in ET.fromstring(data).iter():
            source = el.get("source")
            if source is None:
                continue
            assert "://" not in source and not source.startswith("/"), (name, source)
            target = (Path("/pkg") / base / source).resolve()
            assert target.is_relative_to(Path("/pkg")), (name, source)
            assert str(target.relative_to(Path("/pkg"))) in files, (name, source)


@pytest.mark.parametrize("axis", ["az", "el"])
def test_engine_variant_is_the_same_system_with_the_set_inline(files, ssd, axis):
    variant = ET.fromstring(files[f"resources/engines/{axis}/SystemStructure.ssd"])
    path = "ssd:System/ssd:Elements/ssd:Component"
    for a, b in zip(ssd.findall(path, NS), variant.findall(path, NS)):
        assert a.get("name") == b.get("name")
        assert b.get("source") == f"../../{a.get('name')}.fmu"
        for sub in ("ssd:Connectors", "ssd:Annotations"):
            assert ET.tostring(a.find(sub, NS)) == ET.tostring(b.find(sub, NS))
    cons = variant.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    assert {(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
             c.get("endConnector")) for c in cons} == CONNECTIONS
    _, expected = ssv_values(files[f"resources/{axis}.ssv"])
    inline = {}
    for comp in variant.findall(path, NS):
        [pset] = comp.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                              "ssv:ParameterSet", NS)
        assert pset.get("name") == axis
        for p in pset.iterfind("ssv:Parameters/ssv:Parameter", NS):
            t = p[0]
            inline[f"{comp.get('name')}.{p.get('name')}"] = (t.tag.split("}")[1], t.get("value"),
                                                             t.get("unit"))
    assert inline == expected
    for tag in ("ssd:Units", "ssd:DefaultExperiment"):
        assert ET.tostring(ssd.find(tag, NS)) == ET.tostring(variant.find(tag, NS))


def test_building_twice_gives_the_same_bytes(package, fmu_paths, tmp_path):
    again = tmp_path / "again.ssp"
    assert build.main(["--fmus", str(Path(fmu_paths["controller"]).parent), "--out", str(again)]) == 0
    assert again.read_bytes() == package.read_bytes()


def test_build_without_fmus_is_a_one_line_error(tmp_path, capsys):
    assert build.main(["--fmus", str(tmp_path), "--out", str(tmp_path / "x.ssp")]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(tmp_path / "controller.fmu") in err and "make fmus" in err
    assert not (tmp_path / "x.ssp").exists()
