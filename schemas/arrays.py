"""Numeric arrays on the wire: raw little-endian bytes plus dtype and shape.

A field declared ``Array("<f4", (None, 2))`` holds a read-only ``numpy.ndarray`` in Python and travels as
``{"dtype": "<f4", "shape": [n, 2], "data": <bytes>}`` in msgpack. Decoding is ``numpy.frombuffer``: no copy,
no per-element Python objects. The byte length is checked against dtype and shape before anything is read,
so a truncated or padded payload is rejected, not silently reshaped.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import GetCoreSchemaHandler, GetJsonSchemaHandler
from pydantic_core import core_schema


class Array:
    """Pydantic annotation for a numpy array field with a fixed dtype and a partly fixed shape.

    ``shape`` entries of ``None`` are free; others must match. ``finite=True`` rejects NaN and inf
    (for coordinates); laser ranges allow them (they mean "no return").
    """

    def __init__(self, dtype: str, shape: tuple[int | None, ...], *, finite: bool = True):
        self.dtype = np.dtype(dtype).newbyteorder("<")
        self.shape = shape
        self.finite = finite

    # -- validation -------------------------------------------------------------------------------------
    def _check(self, arr: np.ndarray) -> np.ndarray:
        if arr.ndim != len(self.shape):
            raise ValueError(f"expected {len(self.shape)}-D array, got {arr.ndim}-D")
        for got, want in zip(arr.shape, self.shape):
            if want is not None and got != want:
                raise ValueError(f"expected shape {self.shape}, got {arr.shape}")
        if self.finite and arr.dtype.kind == "f" and arr.size and not np.isfinite(arr).all():
            raise ValueError("array holds NaN or inf where only finite values are allowed")
        return arr

    def _from_wire(self, value: dict) -> np.ndarray:
        if set(value) != {"dtype", "shape", "data"}:
            raise ValueError("array must be a map with exactly dtype, shape, data")
        dtype, shape, data = value["dtype"], value["shape"], value["data"]
        if not isinstance(dtype, str) or np.dtype(dtype) != self.dtype or np.dtype(dtype).byteorder == ">":
            raise ValueError(f"array dtype must be {self.dtype.str}, got {dtype!r}")
        if not isinstance(shape, (list, tuple)) or not all(isinstance(s, int) and s >= 0 for s in shape):
            raise ValueError("array shape must be a list of non-negative ints")
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise ValueError("array data must be raw bytes")
        count = int(np.prod(shape, dtype=np.int64)) if shape else 1
        if len(data) != count * self.dtype.itemsize:
            raise ValueError(f"array data is {len(data)} bytes, shape {list(shape)} needs "
                             f"{count * self.dtype.itemsize}")
        return np.frombuffer(data, dtype=self.dtype).reshape(shape)

    def _cast(self, value: Any) -> np.ndarray:
        """``value`` as this dtype; a value the dtype cannot hold (1e300 as float32 would become inf, which
        a scan reads as "no return") is refused, not rounded to something it does not mean."""
        try:
            with np.errstate(over="raise", invalid="raise"):
                return np.ascontiguousarray(value, dtype=self.dtype)
        except (FloatingPointError, OverflowError) as exc:
            raise ValueError(f"array value out of range for {self.dtype.str} ({exc})") from None

    def validate(self, value: Any) -> np.ndarray:
        if isinstance(value, dict):
            return self._check(self._from_wire(value))
        if isinstance(value, np.ndarray):
            return self._check(self._cast(value))
        if isinstance(value, (list, tuple)):
            arr = self._cast(value)
            if arr.size == 0:
                arr = arr.reshape([0 if s is None else s for s in self.shape])
            return self._check(arr)
        raise ValueError(f"expected an array, got {type(value).__name__}")

    @staticmethod
    def to_wire(arr: np.ndarray) -> dict:
        arr = np.ascontiguousarray(arr)
        if arr.dtype.byteorder == ">":
            arr = arr.astype(arr.dtype.newbyteorder("<"))
        return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": arr.tobytes()}

    # -- pydantic hooks ---------------------------------------------------------------------------------
    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler):
        return core_schema.no_info_plain_validator_function(
            self.validate,
            serialization=core_schema.plain_serializer_function_ser_schema(self.to_wire),
        )

    def __get_pydantic_json_schema__(self, schema: Any, handler: GetJsonSchemaHandler) -> dict:
        return {
            "type": "object",
            "description": (f"numpy array, dtype {self.dtype.str}, shape "
                            f"{['*' if s is None else s for s in self.shape]}; data is the raw "
                            "little-endian bytes (msgpack bin)"),
            "properties": {
                "dtype": {"const": self.dtype.str},
                "shape": {"type": "array", "items": {"type": "integer", "minimum": 0},
                          "minItems": len(self.shape), "maxItems": len(self.shape)},
                "data": {"type": "string", "contentEncoding": "binary"},
            },
            "required": ["dtype", "shape", "data"],
            "additionalProperties": False,
        }
