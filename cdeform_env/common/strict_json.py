"""Strict JSON out: every JSON file or line the project writes is valid JSON (no NaN tokens).

``json.dumps`` writes ``NaN`` and ``Infinity`` by default, which no strict parser (browsers,
``jq``, other languages) reads. :func:`to_jsonable` turns numpy scalars/arrays, tuples, sets and
paths into plain JSON types and non-finite floats into None; :func:`dumps` applies it and
refuses NaN (``allow_nan=False``) as a last guard.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["dumps", "to_jsonable"]


def to_jsonable(obj: Any) -> Any:
    """obj with numpy scalars/arrays, tuples, sets and paths turned into plain JSON types.

    Non-finite floats become None so the output is strict JSON (no NaN / Infinity tokens).
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        items = sorted(obj, key=repr) if isinstance(obj, (set, frozenset)) else obj
        return [to_jsonable(v) for v in items]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, (str, np.str_)):
        return str(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if obj is None:
        return None
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable: {obj!r}")


def dumps(obj: Any, **kwargs: Any) -> str:
    """json.dumps of to_jsonable(obj), never writing NaN or Infinity."""
    return json.dumps(to_jsonable(obj), allow_nan=False, **kwargs)
