"""JSON as the product reads and writes it: strict on both sides.

Reading (:func:`read`, :func:`loads`) refuses what Python's ``json`` lets through: a key
repeated in one object (Python keeps the last silently), nesting deeper than
:data:`MAX_DEPTH` and files larger than a stated size, each an error of the caller's class (a
:class:`~dcs_gcs.errors.DcsError`) naming the file. ``NaN`` / ``Infinity`` literals (which
Python's own writer emits) and numbers that overflow (``1e999``) parse as non-finite floats,
so that the reader that knows the key refuses them by name
(:func:`dcs_gcs.spec.read_typed`).

Writing (:func:`plain`, :func:`dumps`, :func:`write`) turns numpy values into plain ones and
non-finite numbers into ``null`` (the product's "unknown"), and never emits ``NaN`` or
``Infinity`` (``allow_nan=False``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.errors import DcsError

#: Deepest nesting of arrays and objects a file may have (the product's files nest 4 deep).
MAX_DEPTH = 32
#: Largest file :func:`read` reads by default (bytes).
MAX_BYTES = 64 * 2**20


class _Refused(ValueError):
    """A value that parses but is not JSON the product takes."""


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Refused(f"the key {key[:60]!r} appears twice in one object")
        out[key] = value
    return out


def depth(value: Any) -> int:
    """How deeply arrays and objects nest in ``value`` (0 for a scalar); iterative, so any
    depth is measured."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, dict):
            node = list(node.values())
        if isinstance(node, list | tuple):
            deepest = max(deepest, level + 1)
            stack.extend((child, level + 1) for child in node)
    return deepest


def loads(text: str, where: str, error: type[DcsError] = DcsError) -> Any:
    """Parse ``text`` strictly (module docstring); ``error(f"{where}: ...")`` otherwise."""
    try:
        value = json.loads(text, object_pairs_hook=_unique)
    except _Refused as exc:
        raise error(f"{where}: not valid JSON ({exc})") from None
    except json.JSONDecodeError as exc:
        raise error(
            f"{where}: not valid JSON ({exc.msg}: line {exc.lineno} column {exc.colno})"
        ) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise error(f"{where}: not valid JSON ({str(exc)[:120]})") from None
    except RecursionError:
        raise error(f"{where}: not valid JSON (nested deeper than {MAX_DEPTH} levels)") from None
    if depth(value) > MAX_DEPTH:
        raise error(f"{where}: not valid JSON (nested deeper than {MAX_DEPTH} levels)")
    return value


def read(path: str | Path, error: type[DcsError] = DcsError, max_bytes: int = MAX_BYTES) -> Any:
    """The JSON value in the file ``path`` (UTF-8, at most ``max_bytes``), read strictly."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise error(f"{path}: larger than {max_bytes // 2**20} MiB, not a file of ours")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    return loads(text, str(path), error)


def plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as plain values, tuples as lists, keys as
    strings and non-finite numbers as None (written as null)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`plain` ``(value)``, never NaN or Infinity."""
    return json.dumps(plain(value), allow_nan=False, **kwargs)


def write(path: str | Path, value: Any, indent: int | None = 1) -> None:
    """Write ``value`` as JSON (:func:`dumps`) to ``path``."""
    Path(path).write_text(dumps(value, indent=indent), encoding="utf-8")
