"""MAVLink messages as JSON: a JSON Schema per message type from pymavlink's definitions, and the encoder.

The schema names every field with its JSON type, its C type and array length, and its
units and enum in the description, so Foxglove's raw-message panel and any JSON Schema
validator understand the log without the MAVLink XML. Floats that are NaN or infinite
(MAVLink uses NaN for "unknown") are written as null, since JSON has no NaN.

Example:
    >>> from pymavlink.dialects.v20 import ardupilotmega as mavlink
    >>> s = message_schema(mavlink.MAVLink_statustext_message)
    >>> s["title"], s["properties"]["text"]["maxLength"]
    ('mavlink.STATUSTEXT', 50)
    >>> message_json(mavlink.MAVLink_statustext_message(6, b"hi", 0, 0))
    b'{"severity":6,"text":"hi","id":0,"chunk_seq":0}'
"""

from __future__ import annotations

import base64
import json
import math
from functools import cache
from typing import Any

import orjson
from pymavlink.dialects.v20 import ardupilotmega as mavlink

_INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1), "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1), "uint64_t": (0, 2**64 - 1),
}
_encode = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def schema_name(msg_type: type) -> str:
    """The MCAP schema name of a pymavlink message class, e.g. 'mavlink.GLOBAL_POSITION_INT'."""
    return f"mavlink.{msg_type.msgname}"


@cache
def message_schema(msg_type: type) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a pymavlink message class's decoded fields."""
    lengths = dict(zip(msg_type.ordered_fieldnames, msg_type.array_lengths, strict=True))
    units = msg_type.fieldunits_by_name
    enums = msg_type.fieldenums_by_name
    props: dict[str, Any] = {}
    for name, ctype in zip(msg_type.fieldnames, msg_type.fieldtypes, strict=True):
        n = lengths[name]
        notes = [f"{ctype}[{n}]" if n else ctype]
        if name in units:
            notes.append(f"units: {units[name]}")
        if name in enums:
            notes.append(f"enum: {enums[name]}")
        if msg_type.fielddisplays_by_name.get(name) == "bitmask":
            notes.append("bitmask")
        if ctype == "char":
            prop: dict[str, Any] = {"type": "string", "maxLength": max(n, 1)}
        else:
            item = _scalar_schema(ctype)
            prop = {"type": "array", "items": item, "minItems": n, "maxItems": n} if n else dict(item)
        prop["description"] = ", ".join(notes)
        props[name] = prop
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": schema_name(msg_type),
        "description": f"MAVLink message {msg_type.msgname} (id {msg_type.id}), as decoded by pymavlink",
        "type": "object",
        "properties": props,
        "required": list(msg_type.fieldnames),
        "additionalProperties": False,
    }


def _scalar_schema(ctype: str) -> dict[str, Any]:
    if ctype in _INT_RANGES:
        lo, hi = _INT_RANGES[ctype]
        return {"type": "integer", "minimum": lo, "maximum": hi}
    return {"type": ["number", "null"]}  # float/double: null stands for NaN or infinity


UNKNOWN_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mavlink.UNKNOWN",
    "description": "A MAVLink message pymavlink's ardupilotmega dialect does not define: its id and whole frame",
    "type": "object",
    "properties": {"msgid": {"type": "integer", "minimum": 0, "maximum": 2**24 - 1},
                   "frame": {"type": "string", "contentEncoding": "base64"}},
    "required": ["msgid", "frame"],
    "additionalProperties": False,
}


def is_unknown(msg: Any) -> bool:
    return isinstance(msg, mavlink.MAVLink_unknown)


def message_fields(msg: Any) -> dict[str, Any]:
    """The decoded fields of a pymavlink message, in definition order."""
    if is_unknown(msg):
        return {"msgid": int(msg.get_type().split("_")[-1]), "frame": base64.b64encode(bytes(msg.data)).decode()}
    return {name: getattr(msg, name) for name in msg.fieldnames}


def message_json(msg: Any) -> bytes:
    """A pymavlink message's fields as compact JSON bytes (NaN/inf become null)."""
    return to_json(message_fields(msg))


def to_json(value: Any) -> bytes:
    """Any JSON-able value as compact JSON bytes, NaN and infinities written as null.

    orjson (which writes NaN and infinities as null itself) encodes a telemetry frame in a fifth of
    the standard library's time, and the recorder encodes every one; what it refuses (bytes a char
    field failed to decode into text, integers beyond 64 bits, numpy scalars) goes the long way.

    >>> to_json({"heading": float("nan"), "x": [1.5, float("inf")]})
    b'{"heading":null,"x":[1.5,null]}'
    """
    try:
        return orjson.dumps(value)
    except TypeError:
        pass
    try:
        return _encode(value).encode()
    except (ValueError, TypeError):
        return _encode(jsonable(value)).encode()


def jsonable(value: Any) -> Any:
    """`value` with NaN/inf floats as None and bytes as latin-1 text, for strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bytes):
        return value.decode("latin-1")
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    return value
