"""Mutations of the product's input files, as replayable recipes.

A mutation is a list of operations (plain JSON data, so a case can be kept in the corpus and
replayed exactly); :func:`apply_text` / :func:`apply_bytes` / :func:`apply_tlog` turn a seed and
the operations into the mutated file. Operations:

- on bytes: ``["truncate", n]``, ``["byte", pos, value]`` (set one byte), ``["cut", pos, n]``,
  ``["insert", pos, hex]``, ``["repeat", pos, n]``, ``["zero", pos, n]``;
- on a parsed tree (TOML spec, plan.json, sidecar): ``["set", path, value]``,
  ``["delete", path]``, ``["dupkey", path, value]`` (the key written twice),
  ``["nest", path, depth]`` (the value wrapped in ``depth`` lists), ``["drop", path]`` (a
  list item removed), ``["append", path]`` (the last item repeated), ``["flatten", path]``;
  values are JSON, with ``{"$": "nan" | "inf" | "-inf" | "bigint" | "deep" | "long" |
  "many"}`` for what JSON cannot hold or what is too big to keep in a recipe;
- on the lines of a text file (a ``.waypoints``): ``["field", line, k, text]`` (field ``k``
  of a tab-separated line replaced; ``line`` a fraction of the line count, 0 the header),
  ``["line", kind, line]`` with kind ``drop``, ``repeat``, ``swap``, ``blank``, ``join``,
  ``split``, ``spaces`` (tabs as spaces), ``crlf``, ``extra`` (a thirteenth field);
- on a ``.tlog``'s records: ``["field", record, name, value]`` (one field of a decoded
  message re-packed with a valid checksum), ``["records", "drop" | "repeat" | "swap" |
  "reverse", start, n]``.

Trees are written back by small writers of our own (:func:`to_toml`, :func:`to_json`) that
can write what the standard ones refuse: NaN and infinities, keys written twice, any depth.
"""

from __future__ import annotations

import json
import math
import random
import struct
from typing import Any

#: Hostile values for any field (JSON-able; ``{"$": ...}`` expands in :func:`value_of`).
PALETTE: list[Any] = [
    {"$": "nan"}, {"$": "inf"}, {"$": "-inf"}, 0, -0.0, -1, 1, 2, 0.5, 3, 1e-300, 5e-324,
    1e12, 1e13, 1e308, -1e308, 2**31, 2**53 + 1, 2**63 - 1, 2**63, 2**64, 10**30,
    {"$": "bigint"}, "", "x", "double-gyre", "\u0000", "a\nb", {"$": "long"}, True, False,
    None, [], [1.0], [1, 2, 3, 4], [[0, 1, 0, 1]], [[]], {}, {"a": 1}, [{"$": "nan"}, 1],
    {"$": "many"}, {"$": "deep"}, 20, 21, 60, 61, 200, 201, 1000, 1001, 100000, 65535, 65536,
]  # fmt: skip


def value_of(v: Any) -> Any:
    """A recipe value as the Python value it stands for."""
    if isinstance(v, dict) and set(v) == {"$"}:
        kind = v["$"]
        if kind in ("nan", "inf", "-inf"):
            return float(kind)
        if kind == "bigint":
            return 10**400
        if kind == "deep":
            out: Any = 1
            for _ in range(5000):
                out = [out]
            return out
        if kind == "long":
            return "x" * 100_000
        if kind == "many":
            return [0.5] * 100_000
        raise ValueError(kind)
    if isinstance(v, list):
        return [value_of(x) for x in v]
    if isinstance(v, dict):
        return {k: value_of(x) for k, x in v.items()}
    return v


def pick_value(rng: random.Random, original: Any) -> Any:
    """A hostile value, or one made from ``original`` (scaled, negated, as text, wrapped)."""
    if rng.random() < 0.6 or isinstance(original, dict):
        return rng.choice(PALETTE)
    if isinstance(original, bool):
        return rng.choice([not original, int(original), str(original).lower()])
    if isinstance(original, int | float):
        factor = rng.choice([-1, 10, 1e6, 1e-6, 1e300, 0.999, 1.001])
        scaled = original * factor
        return rng.choice([scaled, str(original), [original], int(original) + rng.choice([-1, 1])])
    if isinstance(original, str):
        return rng.choice([original + "x", original.upper(), original * 3, 1, [original]])
    if isinstance(original, list):
        return rng.choice([original[:1], original * 2, [original], original[::-1], {"a": 1}])
    return rng.choice(PALETTE)


# --------------------------------------------------------------------------- bytes
def random_byte_ops(rng: random.Random, size: int, count: int = 1) -> list[list[Any]]:
    ops: list[list[Any]] = []
    for _ in range(count):
        kind = rng.choice(["truncate", "byte", "byte", "byte", "cut", "insert", "repeat", "zero"])
        pos = rng.randrange(max(size, 1))
        if kind == "truncate":
            ops.append(["truncate", pos])
        elif kind == "byte":
            ops.append(["byte", pos, rng.randrange(256)])
        elif kind == "insert":
            junk = bytes(rng.randrange(256) for _ in range(rng.choice([1, 4, 40])))
            ops.append(["insert", pos, junk.hex()])
        else:
            ops.append([kind, pos, rng.choice([1, 8, 64, 1024])])
    return ops


def apply_bytes(data: bytes, ops: list[list[Any]]) -> bytes:
    b = bytearray(data)
    for op in ops:
        kind, pos = op[0], min(op[1], len(b))
        if kind == "truncate":
            del b[pos:]
        elif kind == "byte" and pos < len(b):
            b[pos] = op[2]
        elif kind == "cut":
            del b[pos : pos + op[2]]
        elif kind == "insert":
            b[pos:pos] = bytes.fromhex(op[2])
        elif kind == "repeat":
            b[pos:pos] = b[pos : pos + op[2]]
        elif kind == "zero":
            b[pos : pos + op[2]] = bytes(len(b[pos : pos + op[2]]))
    return bytes(b)


# --------------------------------------------------------------------------- trees
class Dup(list):
    """An object written with a key twice: a list of (key, value) pairs."""


def paths(tree: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a node of ``tree`` (keys and list indices), the root excluded."""
    out = []
    if isinstance(tree, dict):
        for k, v in tree.items():
            out.append((*prefix, k))
            out += paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree[:8]):  # the first items of long lists stand for the rest
            out.append((*prefix, i))
            out += paths(v, (*prefix, i))
    return out


def _get(tree: Any, path: list) -> Any:
    for k in path:
        tree = dict(tree)[k] if isinstance(tree, Dup) else tree[k]
    return tree


def random_tree_ops(rng: random.Random, tree: Any, count: int = 1) -> list[list[Any]]:
    ops: list[list[Any]] = []
    for _ in range(count):
        nodes = paths(tree)
        if not nodes:
            break
        path = list(rng.choice(nodes))
        node = _get(tree, path)
        parent = _get(tree, path[:-1])
        kind = rng.choices(
            ["set", "delete", "dupkey", "nest", "drop", "append", "flatten", "unknown"],
            weights=[50, 8, 8, 5, 8, 6, 5, 4],
        )[0]
        if kind in ("dupkey", "unknown") and not isinstance(parent, dict):
            kind = "set"
        if kind in ("drop", "append", "flatten") and not isinstance(node, list):
            kind = "set"
        if kind == "set":
            ops.append(["set", path, pick_value(rng, node)])
        elif kind == "dupkey":
            ops.append(["dupkey", path, pick_value(rng, node)])
        elif kind == "nest":
            ops.append(["nest", path, rng.choice([1, 2, 40, 3000])])
        elif kind == "unknown":
            ops.append(["set", [*path[:-1], rng.choice(["bogus", "M", "", "nodes "])], 1])
        else:
            ops.append([kind, path])
    return ops


def apply_tree(tree: Any, ops: list[list[Any]]) -> Any:
    """``tree`` (a deep copy) with the tree operations applied; paths that no longer exist
    are skipped (an earlier operation changed the tree)."""
    tree = json.loads(json.dumps(tree))
    dups = [op for op in ops if op[0] == "dupkey"]  # last: they turn objects into pair lists
    for op in [op for op in ops if op[0] != "dupkey"] + dups:
        kind, path = op[0], op[1]
        try:
            parent = _get(tree, path[:-1])
            key = path[-1]
            if kind == "set":
                if isinstance(parent, list) and key >= len(parent):
                    continue
                parent[key] = value_of(op[2])
            elif kind == "delete":
                del parent[key]
            elif kind == "dupkey" and isinstance(parent, dict | Dup):
                pairs = Dup(parent if isinstance(parent, Dup) else parent.items())
                pairs.append((key, value_of(op[2])))
                if path[:-1]:
                    _get(tree, path[:-2])[path[-2]] = pairs
                else:
                    tree = pairs
            elif kind == "nest":
                value = parent[key]
                for _ in range(op[2]):
                    value = [value]
                parent[key] = value
            elif kind == "drop" and parent[key]:
                parent[key].pop(len(parent[key]) // 2)
            elif kind == "append" and parent[key]:
                parent[key].append(parent[key][-1])
            elif kind == "flatten":
                parent[key] = [
                    x for row in parent[key] for x in (row if isinstance(row, list) else [row])
                ]
        except (KeyError, IndexError, TypeError):
            continue
    return tree


def _number(v: float | int, style: str) -> str:
    if isinstance(v, float) and not math.isfinite(v):
        if style == "toml":
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return "NaN" if math.isnan(v) else ("Infinity" if v > 0 else "-Infinity")
    if isinstance(v, int) and abs(v) > 10**4000:
        return "9" * 4400  # beyond Python's 4300-digit limit for int()
    return repr(v)


def _string(s: str) -> str:
    return json.dumps(s)  # a JSON string is a TOML basic string too


def to_json(tree: Any) -> str:
    """JSON text of ``tree`` (with NaN/Infinity, Dup objects, any depth)."""
    out: list[str] = []
    stack: list[Any] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, _Raw):
            out.append(node)
        elif isinstance(node, (Dup, dict)):
            items = list(node) if isinstance(node, Dup) else list(node.items())
            parts: list[Any] = [_Raw("{")]
            for i, (k, v) in enumerate(items):
                parts += [_Raw(("," if i else "") + _string(str(k)) + ":"), v]
            parts.append(_Raw("}"))
            stack.extend(reversed(parts))
        elif isinstance(node, list):
            parts = [_Raw("[")]
            for i, v in enumerate(node):
                parts += ([_Raw(",")] if i else []) + [v]
            parts.append(_Raw("]"))
            stack.extend(reversed(parts))
        elif node is None:
            out.append("null")
        elif isinstance(node, bool):
            out.append("true" if node else "false")
        elif isinstance(node, int | float):
            out.append(_number(node, "json"))
        else:
            out.append(_string(str(node)))
    return "".join(out)


class _Raw(str):
    """Text written as it is by the writers."""


def _toml_value(node: Any) -> str:
    out: list[str] = []
    stack: list[Any] = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, _Raw):
            out.append(n)
        elif isinstance(n, (Dup, dict)):
            items = list(n) if isinstance(n, Dup) else list(n.items())
            parts: list[Any] = [_Raw("{")]
            for i, (k, v) in enumerate(items):
                parts += [_Raw((", " if i else "") + _string(str(k)) + " = "), v]
            parts.append(_Raw("}"))
            stack.extend(reversed(parts))
        elif isinstance(n, list):
            parts = [_Raw("[")]
            for i, v in enumerate(n):
                parts += ([_Raw(", ")] if i else []) + [v]
            parts.append(_Raw("]"))
            stack.extend(reversed(parts))
        elif n is None:
            out.append("null")  # not TOML: the reader must say so
        elif isinstance(n, bool):
            out.append("true" if n else "false")
        elif isinstance(n, int | float):
            out.append(_number(n, "toml"))
        else:
            out.append(_string(str(n)))
    return "".join(out)


def to_toml(tree: Any) -> str:
    """TOML text of a spec-like ``tree``: top-level scalars, then one ``[table]`` per dict
    (Dup objects write a key twice; anything else as an inline value)."""
    items = list(tree) if isinstance(tree, Dup) else list(tree.items())
    lines = []
    tables = []
    for k, v in items:
        if isinstance(v, dict | Dup):
            tables.append((k, v))
        else:
            lines.append(f"{_string(str(k))} = {_toml_value(v)}")
    for name, table in tables:
        lines.append(f"\n[{_string(str(name))}]")
        pairs = list(table) if isinstance(table, Dup) else list(table.items())
        lines += [f"{_string(str(k))} = {_toml_value(v)}" for k, v in pairs]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- text lines
#: Hostile texts for a field of a line ("bigint": more digits than Python's int() takes).
FIELD_TEXTS = [
    "nan", "NaN", "inf", "-inf", "1e309", "-1e309", "bigint", "1e300", "3.5e38", "-3.5e38",
    "-0", "0x10", "1_000", " ", "", "abc", "2147483648", "-2147483649", "65535", "65536",
    "256", "-1", "1.5", "90.0000001", "-90.5", "180.5", "0", "1", "2", "3", "16", "22",
    "\u0663", "\u0000", "1e-320", "4294967296",
]  # fmt: skip
LINE_KINDS = ["drop", "repeat", "swap", "blank", "join", "split", "spaces", "crlf", "extra"]


def random_line_ops(rng: random.Random, count: int = 1) -> list[list[Any]]:
    ops: list[list[Any]] = []
    for _ in range(count):
        where = round(rng.random(), 3)
        if rng.random() < 0.7:
            ops.append(["field", where, rng.randrange(12), rng.choice(FIELD_TEXTS)])
        else:
            ops.append(["line", rng.choice(LINE_KINDS), where])
    return ops


def _field_text(text: str) -> str:
    return "9" * 5000 if text == "bigint" else text


def apply_lines(text: str, ops: list[list[Any]]) -> str:
    """``text`` with the line operations applied (line 0, the header, is reached only by
    ``where == 0``; an operation that does not apply is skipped)."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    for op in ops:
        if not lines:
            break
        where = op[2] if op[0] == "line" else op[1]
        i = min(int(where * len(lines)), len(lines) - 1)
        if op[0] == "field":
            parts = lines[i].split("\t")
            if op[2] < len(parts):
                parts[op[2]] = _field_text(op[3])
            lines[i] = "\t".join(parts)
            continue
        kind = op[1]
        if kind == "drop":
            del lines[i]
        elif kind == "repeat":
            lines.insert(i, lines[i])
        elif kind == "swap" and i + 1 < len(lines):
            lines[i], lines[i + 1] = lines[i + 1], lines[i]
        elif kind == "blank":
            lines.insert(i, "")
        elif kind == "join" and i + 1 < len(lines):
            lines[i : i + 2] = [lines[i] + "\t" + lines[i + 1]]
        elif kind == "split":
            parts = lines[i].split("\t")
            lines[i : i + 1] = ["\t".join(parts[:6]), "\t".join(parts[6:])]
        elif kind == "spaces":
            lines[i] = lines[i].replace("\t", " ")
        elif kind == "crlf":
            lines[i] += "\r"
        elif kind == "extra":
            lines[i] += "\t0"
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- .tlog
_STAMP = struct.Struct(">Q")


def tlog_records(data: bytes) -> list[tuple[bytes, bytes]]:
    """``(stamp, packet)`` of each record of a ``.tlog`` (to the first cut-off one)."""
    from dcs_gcs.link.tlog import packet_length

    out, offset = [], 0
    while offset + 8 < len(data):
        length = packet_length(data, offset + 8)
        if length is None or offset + 8 + length > len(data):
            break
        out.append((data[offset : offset + 8], data[offset + 8 : offset + 8 + length]))
        offset += 8 + length
    return out


#: Messages whose fields :func:`random_tlog_ops` changes, and hostile values by field type.
FIELD_MESSAGES = ("WIND_COV", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HEARTBEAT")
FLOATS = [{"$": "nan"}, {"$": "inf"}, {"$": "-inf"}, 3.4e38, -3.4e38, 0.0, 1e-45, -1.0, 1e6]


def _int_values(fmt: str) -> list[int]:
    bits = struct.calcsize(fmt) * 8
    if fmt.islower():  # signed
        return [-(2 ** (bits - 1)), 2 ** (bits - 1) - 1, -1, 0, 1, 900_000_000, -900_000_000]
    return [0, 1, 2**bits - 1, 2 ** (bits - 1), 1000]


def random_tlog_ops(rng: random.Random, records: list, decoded: list) -> list[list[Any]]:
    """Operations on a log's records (``decoded``: the message of each, or None)."""
    kind = rng.choices(["field", "records", "bytes"], weights=[55, 20, 25])[0]
    if kind == "field":
        chosen = [
            i for i, m in enumerate(decoded) if m is not None and m.get_type() in FIELD_MESSAGES
        ]
        ops = []
        for _ in range(rng.choice([1, 1, 1, 3, 20])):
            i = rng.choice(chosen)
            msg = decoded[i]
            names = msg.get_fieldnames()
            name = rng.choice(names)
            fmt = msg.fieldtypes[names.index(name)] if hasattr(msg, "fieldtypes") else "float"
            pool = FLOATS if fmt in ("float", "double") else _int_values(_struct_code(fmt))
            ops.append(["field", i, name, rng.choice(pool)])
        return ops
    if kind == "records":
        what = rng.choice(["drop", "drop", "repeat", "swap", "reverse"])
        start = rng.randrange(len(records))
        return [["records", what, start, rng.choice([1, 10, 100, len(records)])]]
    size = sum(8 + len(p) for _, p in records)
    return random_byte_ops(rng, size, rng.choice([1, 1, 5, 50]))


def _struct_code(fieldtype: str) -> str:
    return {
        "int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i",
        "uint32_t": "I", "int64_t": "q", "uint64_t": "Q", "char": "B",
    }.get(fieldtype, "I")  # fmt: skip


def decode_records(records: list[tuple[bytes, bytes]]) -> list[Any]:
    from dcs_gcs.link.connection import mavlink

    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = []
    for _, packet in records:
        try:
            out.append(parser.decode(bytearray(packet)))
        except mavlink.MAVError:
            out.append(None)
    return out


def apply_tlog(data: bytes, ops: list[list[Any]]) -> bytes:
    """The log with the operations applied (byte operations act on the whole file)."""
    from dcs_gcs.link.connection import mavlink

    if ops and ops[0][0] not in ("field", "records"):
        return apply_bytes(data, ops)
    records = tlog_records(data)
    decoded = decode_records(records)
    for op in ops:
        if op[0] == "field":
            i, name, value = op[1], op[2], value_of(op[3])
            msg = decoded[i]
            if msg is None:
                continue
            setattr(msg, name, value)
            mav = mavlink.MAVLink(None, msg.get_srcSystem(), msg.get_srcComponent())
            mav.seq = msg.get_seq()
            try:
                packet = msg.pack(mav, force_mavlink1=False)
            except (struct.error, OverflowError, TypeError, ValueError):
                continue
            records[i] = (records[i][0], bytes(packet))
        else:
            _, what, start, n = op
            part = records[start : start + n]
            if what == "drop":
                del records[start : start + n]
            elif what == "repeat":
                records[start:start] = part
            elif what == "reverse":
                records[start : start + n] = part[::-1]
            elif what == "swap" and start + n < len(records):
                records[start], records[start + n] = records[start + n], records[start]
    return b"".join(stamp + packet for stamp, packet in records)
