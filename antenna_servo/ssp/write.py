"""SSD, SSV and SSM XML as bytes, for SSP 1.0 or 2.0 (deterministic: same input, same bytes).

Prefixes are fixed (ssd, ssc, ssv, ssm, osp): libcosim's parser matches element names with
their prefixes literally.  A type element follows the version and the variable's FMU: in
SSP 2.0 an FMI 3.0 variable is written with its FMI 3.0 type (Float64, Int32, ...), an FMI
2.0 one with its FMI 2.0 type (Real, Integer: SSP 2.0 keeps them); SSP 1.0 has only the
FMI 2.0 names.
"""
from xml.etree import ElementTree as ET

from ..fmi.names import NS

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

#: the value classes SSP 1.0 can write (read.TYPES less Binary)
SSP1_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
#: value classes and FMI 3.0 types of real numbers (a unit, a double's text)
REALS = ("Real", "Float64", "Float32")


def q(tag):
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def sub(parent, tag, **attrib):
    return ET.SubElement(parent, q(tag), {k: str(v) for k, v in attrib.items()})


def num(x):
    """Shortest text that reads back as the same double."""
    return repr(float(x))


def type_name(value_class, fmi_type, version):
    """The type element's name of a variable of `value_class` (and FMI type `fmi_type`) in
    SSP `version`; ValueError if SSP 1.0 has none for it."""
    if version == "2.0":
        return fmi_type or value_class
    if value_class not in SSP1_TYPES:
        raise ValueError(f"an FMI {fmi_type or value_class} variable has no SSP 1.0 type")
    return value_class


def value_text(name, value):
    """A value's text for type element `name` (Real, Float64, Int32, Boolean, ...)."""
    if name in REALS:
        return num(value)
    if name == "Boolean":
        return "true" if value else "false"
    if name in ("String", "Enumeration"):
        return str(value)
    return str(int(value))


def type_element(parent, prefix, name, unit, value=None):
    """<prefix:name unit=... value=...> under parent (the unit on real numbers only)."""
    attrib = {} if value is None else {"value": value_text(name, value)}
    if name in REALS and unit is not None:
        attrib["unit"] = unit
    return sub(parent, f"{prefix}:{name}", **attrib)


def annotation(parent, type_, tag, attrib):
    """An ssc:Annotation of `type_` holding one element `tag` (a full '{uri}name' or a bare name)."""
    ann = sub(parent, "ssc:Annotation", type=type_)
    ET.SubElement(ann, tag, attrib)


def units(parent, tag, table):
    """A Units element `tag` under parent: {unit name: BaseUnit attributes}."""
    el = sub(parent, tag)
    for name, base in table.items():
        unit = sub(el, "ssc:Unit", name=name)
        sub(unit, "ssc:BaseUnit", **base)
    return el


def serialize(root):
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
