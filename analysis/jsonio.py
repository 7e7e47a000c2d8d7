"""JSON for results that cross a process or a session: schema version, atomic writes."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pendulab.circuits.atomic import atomic_write_bytes

__all__ = ["SCHEMA_VERSION", "to_jsonable", "dumps", "write_json", "read_json", "atomic_write_bytes"]

SCHEMA_VERSION = 1


def to_jsonable(obj):
    """numpy arrays and scalars to lists and floats; complex to [re, im]; NaN/inf to None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f":  # the common case, a table of floats: no per-element dispatch
            flat = obj.tolist()
            if obj.ndim == 1:
                return flat if np.isfinite(obj).all() else [v if math.isfinite(v) else None for v in flat]
            return to_jsonable(flat)
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (complex, np.complexfloating)):
        return [to_jsonable(obj.real), to_jsonable(obj.imag)]
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def dumps(obj, indent=2) -> str:
    """Plain JSON text (RFC 8259: no NaN or Infinity, which :func:`to_jsonable` makes null)."""
    return json.dumps(to_jsonable(obj), indent=indent, sort_keys=False, allow_nan=False)


def write_json(path: Path | str, obj):
    atomic_write_bytes(path, (dumps(obj) + "\n").encode("utf-8"))


def read_json(path: Path | str, expect_schema: int = SCHEMA_VERSION) -> dict:
    """Read a results file; refuse one of another schema version, naming both."""
    path = Path(path)
    limit = 256 << 20  # 256 MiB: far above any result of ours; /dev/zero is none
    try:
        with open(path, "rb") as fh:
            raw = fh.read(limit + 1)
        if len(raw) > limit:
            raise ValueError(f"{path} is over {limit >> 20} MiB; not a pendulab result")
        data = json.loads(raw.decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{path} is not valid JSON: {str(exc)[:200]}") from None
    version = data.get("schema_version") if isinstance(data, dict) else None
    if version != expect_schema:
        raise ValueError(f"{path} has schema_version {version!r}; this pendulab reads {expect_schema}")
    return data
