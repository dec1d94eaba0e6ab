"""Hypothesis strategies for missions and their files (the readers' property tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.mission.items import GLOBAL_FRAMES, POSITION_COMMANDS, Mission, MissionItem
from dcs_gcs.mission.wire import FRAMES, LOCAL_SCALE, UNSCALED_FRAMES

#: Numbers a MAVLink float field carries (float32 values, NaN for "unset").
FLOAT32 = st.floats(width=32, allow_infinity=False)
FINITE32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
#: Frames as a mission file reads them back (the file's float frames become the _INT ones).
FILE_FRAMES = sorted(f for f in FRAMES if MissionItem.wire_frame(f) == f)
COMMANDS = st.one_of(
    st.sampled_from(sorted(POSITION_COMMANDS)), st.integers(0, 65535), st.just(178)
)
#: A latitude / longitude on the 1e-7 degree grid (what missions hold).
LAT_E7 = st.integers(-900_000_000, 900_000_000)
LON_E7 = st.integers(-1_800_000_000, 1_800_000_000)


@st.composite
def items(draw, seq: int) -> MissionItem:
    """One item a ``MISSION_ITEM_INT`` carries, in a frame files keep."""
    frame = draw(st.sampled_from(FILE_FRAMES))
    command = draw(COMMANDS)
    it = MissionItem(
        seq,
        frame,
        command,
        autocontinue=draw(st.integers(0, 1)),
        param1=draw(FLOAT32),
        param2=draw(FLOAT32),
        param3=draw(FLOAT32),
        param4=draw(FLOAT32),
        z=draw(FINITE32 if frame in GLOBAL_FRAMES and command in POSITION_COMMANDS else FLOAT32),
    )
    if frame in GLOBAL_FRAMES:
        it.x, it.y = draw(LAT_E7), draw(LON_E7)
    elif frame in UNSCALED_FRAMES:  # MAV_FRAME_MISSION: integers
        it.x, it.y = draw(st.integers(-(2**31) + 1, 2**31 - 1)), draw(st.integers(-1000, 1000))
    else:  # local frames: metres, carried as metres * 1e4 in an int32
        limit = (2**31 - 1) / LOCAL_SCALE
        it.x, it.y = (draw(st.floats(-limit, limit)) for _ in range(2))
    return it


@st.composite
def missions(draw, max_items: int = 12) -> Mission:
    """A mission of any items (ArduPilot: home as item 0), home on the 1e-7 degree grid."""
    autopilot = draw(st.sampled_from(["px4", "ardupilot"]))
    lat, lon = draw(LAT_E7), draw(LON_E7)
    alt = float(draw(st.floats(-1000, 1e5, width=32)))
    out: list[MissionItem] = []
    if autopilot == "ardupilot":
        out.append(
            MissionItem(
                0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, x=lat, y=lon, z=alt
            )
        )
    n = draw(st.integers(0, max_items))
    out += [draw(items(len(out) + k)) for k in range(n)]
    if out:
        out[0].current = 1
    return Mission(out, (lat / 1e7, lon / 1e7, alt), autopilot)


def same_items(a: Mission, b: Mission) -> str | None:
    """Where two missions differ as the wire sees them (frames as files write them: the
    ``*_INT`` designations are the same frames), else None."""
    from dcs_gcs.mission import first_difference

    if len(a) != len(b) or a.autopilot != b.autopilot:
        return f"{len(a)} {a.autopilot} items vs {len(b)} {b.autopilot}"
    if not np.array_equal(np.array(a.home), np.array(b.home), equal_nan=True):
        return f"home {a.home} vs {b.home}"
    fields = ("command", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z")
    for p, q in zip(a.items, b.items, strict=True):
        changed = first_difference(p, q, fields)
        if changed or p.file_frame() != q.file_frame() or p.seq != q.seq:
            return f"item {p.seq}: {changed or 'frame or seq'}: {p} vs {q}"
    return None


#: Hostile JSON values for a field of a ``.plan`` (as Python values ``json.dumps`` writes).
JSON_VALUES = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.floats(),  # NaN and infinities: written as NaN / Infinity
        st.integers(-(10**30), 10**30),
        st.just(10**400),
        st.text(max_size=20),
    ),
    lambda inner: st.lists(inner, max_size=8) | st.dictionaries(st.text(max_size=5), inner),
    max_leaves=20,
)
#: Texts for a field of a WPL line: numbers of every form, words, empty.
WPL_TEXTS = st.one_of(
    st.from_regex(r"\A[-+]?(\d{1,12}(\.\d*)?|\.\d+)([eE][-+]?\d{1,4})?\Z"),
    st.sampled_from(["nan", "inf", "-inf", "1e309", "9" * 5000, "0x10", "1_0", "", " "]),
    st.text(max_size=12).filter(lambda s: "\t" not in s and "\n" not in s and "\r" not in s),
)
