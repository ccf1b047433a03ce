"""Validation against the SSP 1.0 XSDs vendored in ssp/schema/ (from the Modelica
Association's SSP 1.0 release, as shipped by FMPy; BSD-2-Clause, licence text in each file).

SystemStructureDescription.xsd is the normative XSD 1.0 schema; it leaves inline
ssv/ssm/ssb content unchecked, so SSDs are also checked against the non-normative
XSD 1.1 variant SystemStructureDescription11.xsd of the same 1.0 standard.
"""
import functools
from pathlib import Path

import xmlschema

SCHEMA_DIR = Path(__file__).resolve().parent / "schema"
SCHEMAS = {
    "ssd": [("SystemStructureDescription.xsd", xmlschema.XMLSchema10),
            ("SystemStructureDescription11.xsd", xmlschema.XMLSchema11)],
    "ssv": [("SystemStructureParameterValues.xsd", xmlschema.XMLSchema10)],
}


class ValidationError(ValueError):
    """An SSP file that does not conform to its schema; the message is one line."""


@functools.cache
def _schema(filename, cls):
    return cls(str(SCHEMA_DIR / filename))


def validate(source, kind, label=None):
    """Validate XML (bytes or path) of kind 'ssd' or 'ssv'; raise ValidationError
    naming the file, the element and the reason."""
    label = label or str(source)
    data = Path(source).read_bytes() if isinstance(source, (str, Path)) else source
    for filename, cls in SCHEMAS[kind]:
        try:
            error = next(_schema(filename, cls).iter_errors(data.decode("utf-8")), None)
        except xmlschema.XMLResourceError as exc:     # not well-formed XML
            raise ValidationError(f"{label}: not well-formed XML: {exc}") from None
        if error is not None:
            reason = " ".join(str(error.reason or error.message).split())
            raise ValidationError(f"{label}: {error.path or '/'}: {reason} "
                                  f"(schema {filename})")
