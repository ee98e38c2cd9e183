"""JSON Schema export of every message, so a non-Python driver can speak the same contract."""

from __future__ import annotations

import json
from pathlib import Path

from .keys import DEFAULT_ROBOT
from .messages import ALL_MESSAGES, MESSAGE_FOR_KEY


def json_schemas() -> dict[str, dict]:
    key_of = {typ.__name__: suffix for suffix, typ in MESSAGE_FOR_KEY.items()}
    out = {}
    for typ in ALL_MESSAGES:
        schema = typ.model_json_schema(mode="serialization")
        schema["description"] = (schema.get("description", "") + "\n\nEncoding: a msgpack map with these "
                                 "fields; arrays are maps of dtype, shape and raw little-endian bytes.").strip()
        if typ.__name__ in key_of:
            schema["x-zenoh-key"] = f"{DEFAULT_ROBOT}/{key_of[typ.__name__]}"
        out[typ.__name__] = schema
    return out


def write_json_schemas(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, schema in json_schemas().items():
        p = folder / f"{name}.schema.json"
        p.write_text(json.dumps(schema, indent=2) + "\n")
        paths.append(p)
    return paths
