"""JSON for the values a Python user passes (numpy scalars and arrays,
ranges, tuples), exactly: floats print as their shortest round-trip repr,
which core reads back to the same bits."""

from __future__ import annotations

import json
from typing import Any


def _plain(v: Any) -> Any:
    # numpy scalars and arrays, without importing numpy when unused.
    item = getattr(v, "item", None)
    tolist = getattr(v, "tolist", None)
    if tolist is not None and getattr(v, "ndim", 0) > 0:
        return tolist()
    if item is not None:
        return item()
    if isinstance(v, (range, set, frozenset)):
        return list(v)
    raise TypeError(f"{type(v).__name__} is not a value of an experiment file")


def dumps(v: Any, *, indent: int | None = None) -> str:
    """``v`` as JSON text (NaN refused by core, not silently written)."""
    return json.dumps(v, default=_plain, indent=indent, ensure_ascii=False)
