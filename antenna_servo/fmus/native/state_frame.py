"""The serialized FMU state's frame (see fmu_core.c), for Python code that edits a state.

    "PYFMUST1" | u32 version | u32 FMI state | f64 time | u32 length + GUID |
    u64 length + payload (the block's JSON) | u64 FNV-1a of all before; little-endian.
"""
import struct

MAGIC = b"PYFMUST1"
VERSION = 1


def _fnv1a(data):
    h = 1469598103934665603
    for b in data:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def unpack(data):
    """(header fields dict, payload bytes) of serialized state bytes; ValueError if malformed."""
    data = bytes(data)
    if data[:8] != MAGIC or len(data) < 44:
        raise ValueError("not a serialized state of the native layer")
    version, machine, time, glen = struct.unpack_from("<IIdI", data, 8)
    guid = data[28:28 + glen]
    (n,) = struct.unpack_from("<Q", data, 28 + glen)
    start = 36 + glen
    payload = data[start:start + n]
    (check,) = struct.unpack_from("<Q", data, start + n)
    if version != VERSION or check != _fnv1a(data[:start + n]):
        raise ValueError("serialized state of another version, or corrupted")
    return {"machine": machine, "time": time, "guid": guid}, payload


def pack(header, payload):
    """Serialized state bytes of `header` (from unpack) around a new payload."""
    guid = header["guid"]
    body = (MAGIC + struct.pack("<IIdI", VERSION, header["machine"], header["time"], len(guid))
            + guid + struct.pack("<Q", len(payload)) + payload)
    return body + struct.pack("<Q", _fnv1a(body))
