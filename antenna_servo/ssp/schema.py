"""Validation against the SSP XSDs vendored in ssp/schema/, one folder per version: ssp1/
(the Modelica Association's SSP 1.0 release, as shipped by FMPy) and ssp2/ (SSP 2.0); both
BSD-2-Clause, the licence text in each file and in ssp2/LICENSE.txt.

SSP 2.0 keeps SSP 1.0's namespaces: a file says its version in its root's `version`
attribute, and `version_of` reads it, so one reader dispatches on it.
SystemStructureDescription.xsd is the normative XSD 1.0 schema of each version; it leaves
inline ssv/ssm/ssb content unchecked, so a written SSD is also checked (`validate`) against
the non-normative XSD 1.1 variant SystemStructureDescription11.xsd of the same version.
"""
import functools
from pathlib import Path

import xmlschema

SCHEMA_DIR = Path(__file__).resolve().parent / "schema"
#: SSP version -> its schema folder
FOLDERS = {"1.0": "ssp1", "2.0": "ssp2"}
VERSIONS = tuple(FOLDERS)
#: the normative schema of each kind of file
NORMATIVE = {"ssd": "SystemStructureDescription.xsd", "ssv": "SystemStructureParameterValues.xsd",
             "ssm": "SystemStructureParameterMapping.xsd"}
#: what a written file is checked against (validate)
SCHEMAS = {
    "ssd": [("SystemStructureDescription.xsd", xmlschema.XMLSchema10),
            ("SystemStructureDescription11.xsd", xmlschema.XMLSchema11)],
    "ssv": [("SystemStructureParameterValues.xsd", xmlschema.XMLSchema10)],
    "ssm": [("SystemStructureParameterMapping.xsd", xmlschema.XMLSchema10)],
}


class ValidationError(ValueError):
    """An SSP file that does not conform to its schema; the message is one line."""


@functools.cache
def schema(version, filename, cls=xmlschema.XMLSchema10):
    """The parsed schema `filename` of SSP `version` ('1.0' or '2.0')."""
    return cls(str(SCHEMA_DIR / FOLDERS[version] / filename))


def normative(kind, version):
    """The normative schema of `kind` ('ssd', 'ssv', 'ssm') of SSP `version`."""
    return schema(version, NORMATIVE[kind])


def version_of(root):
    """The SSP version a parsed root element declares ('1.0', '2.0'), or None if neither."""
    version = (root.get("version") or "").strip()
    return version if version in FOLDERS else None


def validate(source, kind, label=None, version="1.0"):
    """Validate XML (bytes or path) of kind 'ssd', 'ssv' or 'ssm' against both schemas of SSP
    `version`; raise ValidationError naming the file, the element and the reason."""
    label = label or str(source)
    data = Path(source).read_bytes() if isinstance(source, (str, Path)) else source
    for filename, cls in SCHEMAS[kind]:
        try:
            error = next(schema(version, filename, cls).iter_errors(data.decode("utf-8")), None)
        except xmlschema.XMLResourceError as exc:     # not well-formed XML
            raise ValidationError(f"{label}: not well-formed XML: {exc}") from None
        if error is not None:
            reason = " ".join(str(error.reason or error.message).split())
            raise ValidationError(f"{label}: {error.path or '/'}: {reason} "
                                  f"(SSP {version} schema {filename})")
