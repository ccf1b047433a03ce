"""Read and validate an SSP 1.0 or 2.0 package (.ssp), an unpacked folder, or a bare .ssd.

Every SSD, SSV and SSM file is validated before it is read, against the schemas of the
version its root declares (SSP 2.0 keeps SSP 1.0's namespaces; schema.py): one reader for
both versions, one dispatch on the root's `version`.  Supported: one flat system of FMU
components (FMI 2.0 or 3.0), system and component connectors, connections with
ssc:LinearTransformation, ssd:Units, ssd:DefaultExperiment, and parameter bindings on the
system and on components (from .ssv files or inline, with prefix and an optional
.ssm/inline parameter mapping).  Nested systems, SSP-in-SSP components, signal
dictionaries, non-linear transformations, clocks and arrays are refused as unsupported
(each named in the message).

Types read as the master's value classes (fmi/model_description.py): SSP 2.0's Float64 and
Int32 are "Real" and "Integer" (SSP 1.0's names); its other types keep their names.
"""
import urllib.parse
import xml.etree.ElementTree as ET
from pathlib import Path

from ..fmi.archive import extract_once, is_zip
from ..fmi.errors import (CorruptFileError, FileMissingError, UnknownReferenceError,
                          UnsupportedError)
from ..fmi.files import not_regular, require_file
from ..fmi.model_description import FMI3_CLASSES
from ..fmi.names import FMU_TYPE, NS, OSP_NS
from ..fmi.names import OSP_ANNOTATION as OSP_TYPE
from ..fmi.names import STEP_ANNOTATION as STEP_TYPE
from ..fmi.units import from_base_unit_attrs
from . import schema
from .model import (Binding, ComponentSpec, Connection, Connector, ParameterValue,
                    SystemSpec, Transformation)

#: connector and parameter types of SSP 1.0, and those SSP 2.0 adds (FMI 3.0's)
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
TYPES_2 = TYPES + ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                   "Int64", "UInt64", "Clock")
#: how a parameter value's text reads, by its value class
READ_VALUE = {"Real": float, "Float32": float, "Boolean": lambda s: s.strip() in ("true", "1"),
              "String": str, "Enumeration": str}
DEFAULT_SSD = "SystemStructure.ssd"


def value_class(ssp_type):
    """The master's value class of an SSP type name (Float64 -> Real, Int32 -> Integer)."""
    return FMI3_CLASSES.get(ssp_type, ssp_type)


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


#: an SSD, SSV or SSM file may be at most this large, and an attribute this long (names,
#: sources and values are far shorter; the bound keeps parsing and the schema check brief)
MAX_XML_BYTES = 64 << 20
MAX_ATTRIBUTE_CHARS = 1 << 16


def parse_xml(path, kind):
    """Parse `path` and validate it against the SSP schema `kind` ('ssd', 'ssv' or 'ssm')."""
    path = Path(path)
    require_file(path)
    size = path.stat().st_size
    if size > MAX_XML_BYTES:
        raise CorruptFileError(f"{path}: {size >> 20} MiB; an SSP description file may be at "
                               f"most {MAX_XML_BYTES >> 20} MiB")
    try:
        # one feed of the whole text: expat reparses a token cut by a buffer boundary, and
        # ET.parse's 64 kB reads made a 50 MB attribute cost 30 s (quadratic)
        parser = ET.XMLParser()
        parser.feed(path.read_bytes())
        tree = ET.ElementTree(parser.close())
    except OSError as exc:
        raise CorruptFileError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except ET.ParseError as exc:
        raise CorruptFileError(f"{path}: not well-formed XML ({exc})") from None
    except (LookupError, ValueError) as exc:      # an encoding expat cannot read
        raise CorruptFileError(f"{path}: cannot be read as XML ({exc})") from None
    except RecursionError:
        raise CorruptFileError(f"{path}: elements nested too deeply") from None
    root = tree.getroot()
    for element in root.iter():
        for name, value in element.attrib.items():
            if len(value) > MAX_ATTRIBUTE_CHARS:
                tag = element.tag.rsplit("}", 1)[-1]
                raise CorruptFileError(f"{path}: attribute '{name}' of <{tag}> is {len(value)} "
                                       f"characters long; at most {MAX_ATTRIBUTE_CHARS}")
    expected = {"ssd": _q("ssd", "SystemStructureDescription"), "ssv": _q("ssv", "ParameterSet"),
                "ssm": _q("ssm", "ParameterMapping")}[kind]
    if root.tag != expected:
        raise CorruptFileError(f"{path}: root element is {root.tag}, expected {expected}")
    version = schema.version_of(root)
    if version is None:
        raise CorruptFileError(f"{path}: version={root.get('version')!r}; an SSP file is version "
                               f"{' or '.join(schema.VERSIONS)}")
    try:
        first = next(iter(schema.normative(kind, version).iter_errors(tree)), None)
    except RecursionError:
        raise CorruptFileError(f"{path}: elements nested too deeply for the schema check") from None
    if first is not None:
        where = first.path or ""
        reason = (first.reason or str(first)).splitlines()[0]
        raise CorruptFileError(f"{path}: fails the SSP {version} schema at {where}: {reason}")
    return root


def locate(path):
    """(ssd file, package root folder) for a .ssp, a folder or a .ssd (`pkg.ssp#Variant.ssd` allowed)."""
    text = str(path)
    fragment = None
    if "#" in text:
        text, fragment = text.split("#", 1)
    p = Path(text)
    if not p.exists():
        raise FileMissingError(f"{p}: file not found")
    if p.is_dir():
        root = p
    elif not_regular(p):
        raise FileMissingError(f"{p}: {not_regular(p)}")
    elif is_zip(p):
        root = extract_once(p)
    elif p.suffix.lower() == ".ssp":
        raise CorruptFileError(f"{p}: not a valid zip archive")
    else:
        return p, p.parent
    ssd = root / (fragment or DEFAULT_SSD)
    if not ssd.is_file():
        raise FileMissingError(f"{p}: contains no {fragment or DEFAULT_SSD}")
    return ssd, root


def _resolve_uri(base_file, uri, what):
    """A relative URI (RFC 3986) against the folder of `base_file`, as a local path."""
    if len(uri) > 4096 or "\x00" in uri:
        shown = uri[:40].replace("\x00", "\\0")
        raise CorruptFileError(f"{base_file}: {what} '{shown}...' ({len(uri)} characters) is not a "
                               "usable file reference")
    try:
        parsed = urllib.parse.urlparse(uri)
    except ValueError as exc:
        raise CorruptFileError(f"{base_file}: {what} '{uri[:80]}': not a valid URI ({exc})") from None
    if parsed.scheme == "file":
        return Path(urllib.parse.unquote(parsed.path))
    if parsed.scheme or parsed.netloc:
        raise UnsupportedError(f"{base_file}: {what} '{uri}': only relative or file: URIs are supported")
    return (Path(base_file).parent / urllib.parse.unquote(parsed.path)).resolve()


def _type_of(node, prefix="ssc"):
    """(value class, unit, type as written) of the type child (ssc:Real, ssc:Float64 etc.) of
    a connector, or (None, None, None)."""
    for t in TYPES_2:
        child = node.find(_q(prefix, t))
        if child is not None:
            return value_class(t), child.get("unit"), t
    return None, None, None


def _read_units(node, table, where):
    if node is None:
        return
    for u in node.findall(_q("ssc", "Unit")):
        base = u.find(_q("ssc", "BaseUnit"))
        table.add(from_base_unit_attrs(u.get("name"), {} if base is None else base.attrib), where)


def _read_connectors(node, where):
    out = {}
    holder = node.find(_q("ssd", "Connectors"))
    if holder is None:
        return out
    for c in holder.findall(_q("ssd", "Connector")):
        if c.find(_q("ssc", "Dimension")) is not None:
            raise UnsupportedError(f"{where}: connector '{c.get('name')}': arrays (SSP 2.0 ssc:Dimension) "
                                   "are not supported")
        t, unit, written = _type_of(c)
        out[c.get("name")] = Connector(c.get("name"), c.get("kind"), t, unit, written)
    return out


def read_ssv(path, units=None, prefix=""):
    """Parameter values of an .ssv file (names with `prefix` prepended)."""
    root = parse_xml(path, "ssv")
    return _read_parameter_set(root, path, units, prefix)


def _read_parameter_set(root, origin, units, prefix):
    if units is not None:
        _read_units(root.find(_q("ssv", "Units")), units, origin)
    values = []
    params = root.find(_q("ssv", "Parameters"))
    for p in [] if params is None else params.findall(_q("ssv", "Parameter")):
        name = prefix + p.get("name")
        for t in TYPES_2:
            child = p.find(_q("ssv", t))
            if child is None:
                continue
            if t in ("Binary", "Clock"):
                raise UnsupportedError(f"{origin}: parameter '{name}': {t} values are not supported")
            cls = value_class(t)
            listed = cls not in ("String", "Enumeration") and len((child.get("value") or "").split()) > 1
            if p.find(_q("ssc", "Dimension")) is not None or listed:
                raise UnsupportedError(f"{origin}: parameter '{name}': array values (SSP 2.0) are "
                                       "not supported")
            value = READ_VALUE.get(cls, int)(child.get("value"))
            values.append(ParameterValue(name, cls, value, child.get("unit"), f"{origin}",
                                         p.get("description") or "", t))
    return values


#: largest |factor| or |offset| of a linear transformation taken as meant (unit conversions span
#: at most ~1e24); beyond it, or non-finite (xs:double allows NaN and INF), the file is refused
TRANSFORMATION_LIMIT = 1e30


def _linear_transformation(lin, where):
    """Transformation of an ssc:LinearTransformation element, or None; `where` names it."""
    if lin is None:
        return None
    values = []
    for attr, default in (("factor", 1.0), ("offset", 0.0)):
        text = lin.get(attr)
        try:
            v = default if text is None else float(text)
        except ValueError:
            raise CorruptFileError(f"{where}: ssc:LinearTransformation {attr}={text!r} is not a "
                                   "number") from None
        if not abs(v) <= TRANSFORMATION_LIMIT:
            raise CorruptFileError(f"{where}: ssc:LinearTransformation {attr}={text!r} is "
                                   f"{'not finite' if v != v or abs(v) == float('inf') else 'absurd'}"
                                   f" (|{attr}| must be at most {TRANSFORMATION_LIMIT:g})")
        values.append(v)
    return Transformation(*values)


def _read_mapping(node, binding_node, ssd_file):
    """Mapping entries {source name: (target name, Transformation or None)} of a binding."""
    mapping = binding_node.find(_q("ssd", "ParameterMapping"))
    if mapping is None:
        return None
    source = mapping.get("source")
    if source:
        root = parse_xml(_resolve_uri(ssd_file, source, "parameter mapping"), "ssm")
    else:
        root = mapping.find(_q("ssm", "ParameterMapping"))
        if root is None:
            return None
    entries = {}
    for e in root.findall(_q("ssm", "MappingEntry")):
        tr = _linear_transformation(e.find(_q("ssc", "LinearTransformation")),
                                    f"{source or ssd_file}: parameter mapping entry "
                                    f"{e.get('source')} -> {e.get('target')}")
        entries[e.get("source")] = (e.get("target"), tr)
    return entries


def _read_bindings(node, element, ssd_file, units):
    bindings = []
    holder = node.find(_q("ssd", "ParameterBindings"))
    if holder is None:
        return bindings
    for b in holder.findall(_q("ssd", "ParameterBinding")):
        mime = b.get("type", "application/x-ssp-parameter-set")
        if mime != "application/x-ssp-parameter-set":
            raise UnsupportedError(f"{ssd_file}: parameter binding of type '{mime}' is not supported")
        if b.get("sourceBase", "SSD") != "SSD":
            raise UnsupportedError(f"{ssd_file}: parameter binding with sourceBase='component' "
                                   "is not supported")
        prefix = b.get("prefix", "")
        source = b.get("source")
        if source:
            path = _resolve_uri(ssd_file, source, "parameter binding source")
            values = read_ssv(path, units, prefix)
        else:
            inline = b.find(_q("ssd", "ParameterValues"))
            pset = None if inline is None else inline.find(_q("ssv", "ParameterSet"))
            if pset is None:
                raise CorruptFileError(f"{ssd_file}: a parameter binding{' of ' + element if element else ''} "
                                       "has neither a source nor inline parameter values")
            path = None
            values = _read_parameter_set(pset, f"{ssd_file} (inline parameter set)", units, prefix)
        mapping = _read_mapping(node, b, ssd_file)
        if mapping is not None:
            mapped = []
            for v in values:
                if v.name in mapping:
                    target, tr = mapping[v.name]
                    value = v.value if tr is None else tr.factor * v.value + tr.offset
                    mapped.append(ParameterValue(target, v.type, value, None if tr else v.unit,
                                                 f"{v.origin} (mapped)"))
                else:
                    mapped.append(v)
            values = mapped
        bindings.append(Binding(element, path, values))
    return bindings


def _find_parameter_sets(root):
    found = {}
    for path in sorted(Path(root).rglob("*.ssv")):
        found.setdefault(path.stem, path)
        try:
            name = ET.parse(path).getroot().get("name")
        except ET.ParseError:
            continue
        if name:
            found.setdefault(name, path)
    return found


def _annotation(node, kind):
    """The ssc:Annotation of `kind` under node's ssd:Annotations, or None."""
    holder = node.find(_q("ssd", "Annotations"))
    for a in [] if holder is None else holder.findall(_q("ssc", "Annotation")):
        if a.get("type") == kind:
            return a
    return None


def _seconds_attr(el, attr, where):
    text = el.get(attr)
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise CorruptFileError(f"{where}: {attr}={text!r} is not a number") from None
    if not (0 < value <= 1e9):
        raise CorruptFileError(f"{where}: {attr}={text!r} must be a positive number of seconds")
    return value


def _component_step(el, where):
    """(kind, value, source) from a component's SSD annotations: this project's
    StepConstraint, else OSP's StepSizeHint (a largest step); None if neither."""
    ours = _annotation(el, STEP_TYPE)
    c = None if ours is None else ours.find("StepConstraint")
    if c is not None and c.get("kind") in ("sampled", "continuous", "memoryless"):
        kind = c.get("kind")
        if kind == "memoryless":
            return ("memoryless", None, "the SSD's step-constraint annotation")
        attr = "samplePeriod" if kind == "sampled" else "maxStepSize"
        return (kind, _seconds_attr(c, attr, f"{where} StepConstraint"),
                "the SSD's step-constraint annotation")
    osp = _annotation(el, OSP_TYPE)
    hint = None if osp is None else osp.find(f"{{{OSP_NS}}}StepSizeHint")
    if hint is not None:
        return ("continuous", _seconds_attr(hint, "value", f"{where} osp:StepSizeHint"),
                "osp:StepSizeHint in the SSD")
    return None


def read_system(path):
    """Read `path` (.ssp, folder or .ssd) into a SystemSpec, validating every file."""
    ssd_file, root_dir = locate(path)
    root = parse_xml(ssd_file, "ssd")
    system = root.find(_q("ssd", "System"))
    spec = SystemSpec(name=system.get("name"), ssd_file=ssd_file, source=Path(str(path)))
    _read_units(root.find(_q("ssd", "Units")), spec.units, ssd_file)
    exp = root.find(_q("ssd", "DefaultExperiment"))
    if exp is not None:
        spec.start_time = float(exp.get("startTime")) if exp.get("startTime") else None
        spec.stop_time = float(exp.get("stopTime")) if exp.get("stopTime") else None
        osp = _annotation(exp, OSP_TYPE)
        algo = None if osp is None else osp.find(f"{{{OSP_NS}}}Algorithm/{{{OSP_NS}}}FixedStepAlgorithm")
        if algo is not None:
            spec.base_step = _seconds_attr(algo, "baseStepSize", f"{ssd_file}: osp:FixedStepAlgorithm")
    if system.find(_q("ssd", "SignalDictionaries")) is not None:
        raise UnsupportedError(f"{ssd_file}: signal dictionaries are not supported")
    spec.connectors = _read_connectors(system, ssd_file)
    elements = system.find(_q("ssd", "Elements"))
    for el in [] if elements is None else list(elements):
        tag = el.tag.split("}")[-1]
        name = el.get("name")
        if tag != "Component":
            raise UnsupportedError(f"{ssd_file}: element '{name}' is a {tag}; only FMU components "
                                   "in one flat system are supported")
        mime = el.get("type", FMU_TYPE)
        if mime != FMU_TYPE:
            raise UnsupportedError(f"{ssd_file}: component '{name}' has type '{mime}'; only FMUs "
                                   "are supported")
        if el.get("implementation", "any") == "ModelExchange":
            raise UnsupportedError(f"{ssd_file}: component '{name}' requests ModelExchange; "
                                   "only CoSimulation is supported")
        if name in spec.components:
            raise CorruptFileError(f"{ssd_file}: component name '{name}' is not unique")
        source = _resolve_uri(ssd_file, el.get("source"), f"component '{name}' source")
        comp = ComponentSpec(name, source, _read_connectors(el, ssd_file), el.get("implementation", "any"))
        comp.bindings = _read_bindings(el, name, ssd_file, spec.units)
        comp.step_constraint = _component_step(el, f"{ssd_file}: component '{name}'")
        spec.components[name] = comp
    spec.bindings = _read_bindings(system, None, ssd_file, spec.units)
    conns = system.find(_q("ssd", "Connections"))
    for c in [] if conns is None else conns.findall(_q("ssd", "Connection")):
        for t in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                  "EnumerationMappingTransformation"):
            if c.find(_q("ssc", t)) is not None:
                raise UnsupportedError(f"{ssd_file}: connection {c.get('startElement')}."
                                       f"{c.get('startConnector')}: ssc:{t} is not supported")
        conn = Connection(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                          c.get("endConnector"), None,
                          c.get("suppressUnitConversion", "false") == "true")
        conn.transformation = _linear_transformation(c.find(_q("ssc", "LinearTransformation")),
                                                     f"{ssd_file}: connection {conn.label}")
        spec.connections.append(conn)
    for conn in spec.connections:
        for element, connector in ((conn.start_element, conn.start_connector),
                                   (conn.end_element, conn.end_connector)):
            holder = spec.connectors if element is None else (
                spec.components[element].connectors if element in spec.components else None)
            if holder is None:
                raise UnknownReferenceError(f"{ssd_file}: connection {conn.label}: unknown "
                                            f"component '{element}'")
            if connector not in holder:
                owner = "the system" if element is None else f"component '{element}'"
                raise UnknownReferenceError(f"{ssd_file}: connection {conn.label}: {owner} has no "
                                            f"connector '{connector}'")
    spec.parameter_sets = _find_parameter_sets(root_dir)
    return spec


def select_parameter_set(spec, name_or_path):
    """Replace the system-level file bindings by the parameter set `name_or_path`.

    `name_or_path` is an .ssv file, or the file stem / ssv:ParameterSet name
    of an .ssv in the package.  Component-level and inline bindings stay.
    """
    candidate = Path(name_or_path)
    if candidate.suffix == ".ssv" and candidate.is_file():
        path = candidate
    elif name_or_path in spec.parameter_sets:
        path = spec.parameter_sets[name_or_path]
    else:
        known = ", ".join(sorted(spec.parameter_sets)) or "none"
        raise UnknownReferenceError(f"{spec.ssd_file}: no parameter set '{name_or_path}' "
                                    f"(available: {known})")
    kept = [b for b in spec.bindings if b.source is None]
    spec.bindings = kept + [Binding(None, path, read_ssv(path, spec.units))]
    return path
