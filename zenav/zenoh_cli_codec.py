"""zenav messages for zenoh-cli (PyPI ``zenoh-cli``): ``zenoh subscribe --decoder zenav`` prints JSON, not base64.

zenoh-cli loads codecs from the entry-point groups ``zenoh_cli.codecs.decoders`` and
``zenoh_cli.codecs.encoders``; a decoder is ``f(key, payload: bytes) -> str`` and an encoder
``f(key, value: str) -> bytes``. zenav registers (in ``pyproject.toml``):

- decoder ``zenav``: the message type is found from the key (``schemas.MESSAGE_FOR_KEY``) and the payload is
  validated like a service would; numeric arrays are summarised (dtype, shape, min, max). A key zenav does
  not know, or a payload that is not its message, is still shown as generic msgpack, with the reason.
- decoder ``zenav-full``: the same with arrays printed in full.
- encoder ``zenav``: a JSON object validated as the key's message type and sent as msgpack, e.g.
  ``zenoh --mode client --connect tcp/localhost:7447 put -k robot/r1/goal --encoder zenav
  -v '{"pose": {"x": 9, "y": 3, "yaw": 0}, "id": "by-hand"}'``.

Every output is one JSON line (zenoh-cli prints one line per sample).
"""

from __future__ import annotations

import base64
import json
import math
from typing import Any

import msgpack
import numpy as np

ARRAY_KEYS = {"dtype", "shape", "data"}  # how schemas/arrays.py puts an array on the wire


def _message_type(key: str):
    """The zenav message type carried on ``key`` (any robot namespace), or None."""
    from schemas import MESSAGE_FOR_KEY

    parts = key.split("/")
    # The robot namespace is not fixed (robot/r1, fleet/a/robot7): try each suffix of the key, longest first.
    for i in range(1, len(parts)):
        suffix = "/".join(parts[i:])
        if suffix.startswith("alive/") or suffix == "alive":
            return None
        typ = MESSAGE_FOR_KEY.get(suffix)
        if typ is not None:
            return typ
    return None


def _jsonable(value: Any, full: bool) -> Any:
    """Messages as JSON: arrays summarised (or in full), enums by value, NaN/inf as strings, bytes as base64."""
    if isinstance(value, np.ndarray):
        if full:
            return _jsonable(value.tolist(), full)
        out: dict[str, Any] = {"array": value.dtype.str, "shape": list(value.shape)}
        finite = value[np.isfinite(value)] if value.dtype.kind == "f" else value
        if finite.size:
            out["min"] = round(float(finite.min()), 4)
            out["max"] = round(float(finite.max()), 4)
        if value.dtype.kind == "f" and finite.size != value.size:
            out["non_finite"] = int(value.size - finite.size)
        return out
    if isinstance(value, dict):
        if set(value) == ARRAY_KEYS and isinstance(value.get("data"), (bytes, bytearray)):
            try:  # a wire array in a payload decoded without its schema
                arr = np.frombuffer(value["data"], dtype=np.dtype(value["dtype"])).reshape(value["shape"])
                return _jsonable(arr, full)
            except (TypeError, ValueError):
                pass
        return {str(k): _jsonable(v, full) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, full) for v in value]
    if isinstance(value, (bytes, bytearray, memoryview)):
        return {"base64": base64.b64encode(bytes(value)).decode()}
    if hasattr(value, "value") and not isinstance(value, (int, float, str, bool)):  # enums
        return value.value
    if hasattr(value, "model_dump"):  # nested pydantic models
        return _jsonable(dict(value), full)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def decode_payload(key: str, payload: bytes, full: bool = False) -> dict[str, Any]:
    """One sample as a JSON-ready dict: ``{"key", "type", ...fields}`` or ``{"key", "error", ...}``."""
    from schemas import MessageError

    key = str(key)
    typ = _message_type(key)
    why = None
    if typ is not None:
        try:
            msg = typ.decode(payload)
            return {"key": key, "type": typ.__name__, **_jsonable(dict(msg), full)}
        except MessageError as exc:
            why = str(exc)
    try:
        data = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several types; all mean "not msgpack"
        return {"key": key, "error": why or f"not msgpack ({type(exc).__name__})", "bytes": len(payload),
                "base64": base64.b64encode(bytes(payload)).decode()}
    out: dict[str, Any] = {"key": key, "msgpack": _jsonable(data, full)}
    if why:
        out["error"] = why
    return out


def decode(key, value: bytes) -> str:
    """zenoh-cli decoder ``zenav``."""
    return json.dumps(decode_payload(str(key), value, full=False), default=str)


def decode_full(key, value: bytes) -> str:
    """zenoh-cli decoder ``zenav-full``: arrays in full."""
    return json.dumps(decode_payload(str(key), value, full=True), default=str)


def encode(key, value: str) -> bytes:
    """zenoh-cli encoder ``zenav``: a JSON object validated as the key's message type, sent as msgpack."""
    typ = _message_type(str(key))
    if typ is None:
        raise ValueError(f"zenav has no message type for key {key!s}")
    return typ.model_validate_json(value).encode()


def decode_rest(text: str, full: bool = False) -> list[dict[str, Any]]:
    """Decode what the router's REST API returns: a GET's JSON list, or ``data:`` lines of an SSE stream.
    Each item's ``value`` is the payload in base64 (msgpack is not text, so the REST plugin encodes it)."""
    text = text.strip()
    if text.startswith("["):
        items = json.loads(text)
    else:
        items = [json.loads(line[5:]) for line in text.splitlines() if line.startswith("data:")]
    out = []
    for item in items:
        value = item.get("value")
        if isinstance(value, str):
            try:
                payload = base64.b64decode(value, validate=True)
            except ValueError:
                payload = value.encode()
            out.append(decode_payload(item.get("key", ""), payload, full))
        else:  # JSON or numbers: the REST plugin already shows them as they are
            out.append({"key": item.get("key", ""), "value": value})
    return out


def main(argv: list[str] | None = None) -> int:
    """``curl -s 'localhost:8000/robot/r1/**' | python -m zenav.zenoh_cli_codec``: one JSON line per message."""
    import argparse
    import sys

    p = argparse.ArgumentParser(prog="python -m zenav.zenoh_cli_codec", description=main.__doc__)
    p.add_argument("--full", action="store_true", help="print arrays in full")
    args = p.parse_args(argv)
    if sys.stdin.isatty():
        p.error("pipe the output of curl on the router's REST API into me")
    try:
        for line in decode_rest(sys.stdin.read(), args.full):
            print(json.dumps(line, default=str), flush=True)
    except json.JSONDecodeError as exc:
        print(f"zenoh_cli_codec: input is not the REST API's JSON ({exc})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
