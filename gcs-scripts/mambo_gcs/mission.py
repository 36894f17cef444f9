"""Mission files (QGC WPL 110, QGroundControl .plan) and the MAVLink mission protocol with
pymavlink: upload, download and the field-by-field comparison of the two.

Items are uploaded as MISSION_ITEM_INT (lat/lon degrees * 1e7), or as the legacy float
MISSION_ITEM; each MISSION_REQUEST_INT / MISSION_REQUEST the autopilot sends (re-requests
included) is answered, until the MISSION_ACK. Used by upload_mission.py, fly_mission.py,
make_missions.py and the tests; the link comes from `mambo_gcs.pymavlink_link.connect`.
"""

from __future__ import annotations

import json
import math
import struct
import time
from dataclasses import dataclass, replace
from typing import Iterable

from mambo_gcs.pymavlink_link import mavlink, recv_from_target

# Frames whose x/y are latitude/longitude (deg * 1e7 in MISSION_ITEM_INT).
GLOBAL_FRAMES = {0, 3, 5, 6, 10, 11}
# MAV_FRAME_MISSION: x/y are plain params 5/6, unscaled in MISSION_ITEM_INT.
MISSION_FRAME = 2


class MissionError(Exception):
    """The autopilot refused the upload or a transfer timed out."""


class MissionRefused(MissionError):
    """A MISSION_ACK with an error result."""

    def __init__(self, result: int, during: str):
        self.result = result
        self.name = result_name(result)
        super().__init__(f"{during}: autopilot answered MISSION_ACK {self.name} ({result})")


def result_name(result: int) -> str:
    """MAV_MISSION_RESULT name of a numeric result."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry else f"MAV_MISSION_RESULT_{result}"


@dataclass(frozen=True)
class Item:
    """One mission item as in the file: x/y are degrees in global frames, metres in local."""
    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float

    def int_xy(self) -> tuple[int, int]:
        """x/y as MISSION_ITEM_INT carries them."""
        if self.frame in GLOBAL_FRAMES:
            scale = 1e7
        elif self.frame == MISSION_FRAME:
            scale = 1.0
        else:
            scale = 1e4
        return _to_i32(self.x * scale), _to_i32(self.y * scale)


def _to_i32(v: float) -> int:
    if not math.isfinite(v):
        return 0
    return max(-2**31, min(2**31 - 1, int(round(v))))


def f32(v: float) -> bytes:
    """The float32 bit pattern of v (what goes over the wire); NaN compares by bits."""
    return struct.pack("<f", v)


# ---------------------------------------------------------------- files

def _num(v) -> float:
    return float("nan") if v is None else float(v)


def load_wpl(text: str) -> list[Item]:
    """Parse a QGC WPL 110 file (tab or space separated, 12 columns)."""
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines or not lines[0].startswith("QGC WPL"):
        raise ValueError("not a QGC WPL file: the first line must be 'QGC WPL 110'")
    if lines[0].split()[2:3] != ["110"]:
        raise ValueError(f"unsupported QGC WPL version: {lines[0]!r}")
    items = []
    for n, ln in enumerate(lines[1:], start=1):
        f = ln.split()
        if len(f) != 12:
            raise ValueError(f"line {n + 1}: expected 12 columns, got {len(f)}: {ln!r}")
        items.append(Item(seq=int(f[0]), current=int(f[1]), frame=int(f[2]),
                          command=int(f[3]), param1=float(f[4]), param2=float(f[5]),
                          param3=float(f[6]), param4=float(f[7]), x=float(f[8]),
                          y=float(f[9]), z=float(f[10]), autocontinue=int(float(f[11]))))
    for i, it in enumerate(items):
        if it.seq != i:
            raise ValueError(f"item {i} has seq {it.seq}: sequence numbers must be 0..n-1")
    return items


def load_plan(text: str) -> list[Item]:
    """Parse a QGroundControl .plan JSON file (mission.items, SimpleItem only)."""
    doc = json.loads(text)
    if doc.get("fileType") != "Plan":
        raise ValueError("not a QGroundControl plan: fileType must be 'Plan'")
    items = []
    for n, raw in enumerate(doc["mission"]["items"]):
        if raw.get("type") != "SimpleItem":
            raise ValueError(f"mission item {n}: only SimpleItem is supported, "
                             f"got {raw.get('type')}")
        p = [_num(v) for v in raw["params"]]
        if len(p) != 7:
            raise ValueError(f"mission item {n}: params must have 7 entries")
        items.append(Item(seq=n, frame=int(raw["frame"]), command=int(raw["command"]),
                          current=1 if n == 0 else 0,
                          autocontinue=1 if raw.get("autoContinue", True) else 0,
                          param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                          x=p[4], y=p[5], z=p[6]))
    return items


def load_mission(path: str) -> list[Item]:
    """Items of a .plan (JSON) or QGC WPL 110 file, by content."""
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    if text.lstrip().startswith("{"):
        return load_plan(text)
    return load_wpl(text)


def format_wpl(items: Iterable[Item]) -> str:
    """QGC WPL 110 text of items (round-trips through load_wpl)."""
    out = ["QGC WPL 110"]
    for it in items:
        cols = [it.seq, it.current, it.frame, it.command, it.param1, it.param2, it.param3,
                it.param4, it.x, it.y, it.z, it.autocontinue]
        out.append("\t".join(_fmt(c) for c in cols))
    return "\n".join(out) + "\n"


def _fmt(v) -> str:
    if isinstance(v, int):
        return str(v)
    if math.isnan(v):
        return "nan"
    return repr(float(v)) if v != int(v) else f"{v:.1f}"


# ---------------------------------------------------------------- protocol

def send_item(master, it: Item, legacy: bool, mission_type: int = 0) -> None:
    """Send one item as MISSION_ITEM (float, legacy) or MISSION_ITEM_INT."""
    ts, tc = master.target_system, master.target_component
    if legacy:
        master.mav.mission_item_send(ts, tc, it.seq, it.frame, it.command, it.current,
                                     it.autocontinue, it.param1, it.param2, it.param3,
                                     it.param4, it.x, it.y, it.z, mission_type)
    else:
        x, y = it.int_xy()
        master.mav.mission_item_int_send(ts, tc, it.seq, it.frame, it.command, it.current,
                                         it.autocontinue, it.param1, it.param2, it.param3,
                                         it.param4, x, y, it.z, mission_type)


# Mission transfer timing, as PX4's mavlink_mission.h: a request (or item) unanswered for
# RETRY_S is sent again; PROTOCOL_TIMEOUT_S without progress ends the transfer
# (MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT, MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT).
RETRY_S = 0.25
PROTOCOL_TIMEOUT_S = 5.0


def upload(master, items: list[Item], legacy: bool = False, timeout: float = 30.0,
           mission_type: int = 0, progress=None) -> None:
    """Upload items; return on MISSION_ACK ACCEPTED, raise MissionRefused on an error ACK
    and MissionError after PROTOCOL_TIMEOUT_S without progress (or `timeout` in all).
    MISSION_COUNT is sent again every RETRY_S until the first request comes, and the last
    item likewise until the ACK (the autopilot answers a repeated last item with the same
    ACK, so a lost final ACK costs one retry, never a second upload)."""
    ts, tc = master.target_system, master.target_component
    deadline = time.monotonic() + timeout
    master.mav.mission_count_send(ts, tc, len(items), mission_type)
    sent: set[int] = set()
    highest = -1
    last_progress = last_send = time.monotonic()
    while time.monotonic() < deadline:
        wait = max(0.0, min(last_send + RETRY_S, last_progress + PROTOCOL_TIMEOUT_S)
                   - time.monotonic())
        m = recv_from_target(master, ["MISSION_REQUEST", "MISSION_REQUEST_INT",
                                      "MISSION_ACK"], deadline, wait)
        now = time.monotonic()
        if m is not None and getattr(m, "mission_type", 0) == mission_type:
            if m.get_type() == "MISSION_ACK":
                if m.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise MissionRefused(m.type, "upload")
                if not items or len(items) - 1 in sent:
                    return
                # An ACCEPTED before our last item belongs to another transfer.
                continue
            if not 0 <= m.seq < len(items):
                raise MissionError(f"upload: the autopilot requested seq {m.seq} of {len(items)}")
            if m.seq > highest:
                highest, last_progress = m.seq, now
            send_item(master, items[m.seq], legacy, mission_type)
            sent.add(m.seq)
            last_send = now
            if progress:
                progress(m.seq, len(items))
            continue
        if now - last_progress >= PROTOCOL_TIMEOUT_S:
            raise MissionError(f"upload: no progress for {PROTOCOL_TIMEOUT_S} s "
                               f"({len(sent)} of {len(items)} sent)")
        if now - last_send >= RETRY_S:
            last_send = now
            if highest < 0:
                master.mav.mission_count_send(ts, tc, len(items), mission_type)
            elif items and highest == len(items) - 1:
                send_item(master, items[-1], legacy, mission_type)
    raise MissionError(f"upload: no MISSION_ACK within {timeout} s")


def download(master, legacy: bool = False, timeout: float = 30.0,
             mission_type: int = 0) -> list[Item]:
    """Download the stored mission. With legacy=True the items are requested with
    MISSION_REQUEST (and arrive as float MISSION_ITEM), else with MISSION_REQUEST_INT.
    Each request is sent again every RETRY_S until answered; PROTOCOL_TIMEOUT_S without
    progress (or `timeout` in all) raises MissionError.
    Returned items carry x/y as on the wire: degrees (float32 for legacy, int/1e7 for int)."""
    ts, tc = master.target_system, master.target_component
    deadline = time.monotonic() + timeout

    def ask(send, types, accept, what):
        """send() every RETRY_S until a message of `types` that accept() takes."""
        start = time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - start < PROTOCOL_TIMEOUT_S:
            send()
            end = time.monotonic() + RETRY_S
            while time.monotonic() < end:
                m = recv_from_target(master, types, deadline, end - time.monotonic())
                if m is None:
                    break
                if getattr(m, "mission_type", 0) != mission_type:
                    continue
                if m.get_type() == "MISSION_ACK":
                    raise MissionRefused(m.type, what)
                if accept(m):
                    return m
        raise MissionError(f"download: no answer to {what} for {PROTOCOL_TIMEOUT_S} s")

    m = ask(lambda: master.mav.mission_request_list_send(ts, tc, mission_type),
            ["MISSION_COUNT"], lambda m: True, "MISSION_REQUEST_LIST")
    count = m.count
    items: list[Item] = []
    want = "MISSION_ITEM" if legacy else "MISSION_ITEM_INT"
    for seq in range(count):
        if legacy:
            send = lambda: master.mav.mission_request_send(ts, tc, seq, mission_type)  # noqa: E731
        else:
            send = lambda: master.mav.mission_request_int_send(ts, tc, seq, mission_type)  # noqa: E731
        got = ask(send, [want, "MISSION_ACK"], lambda m: m.seq == seq,
                  f"the request of seq {seq}")
        items.append(item_from_msg(got))
    master.mav.mission_ack_send(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mission_type)
    return items


def item_from_msg(m) -> Item:
    """An Item from a received MISSION_ITEM or MISSION_ITEM_INT."""
    x, y = float(m.x), float(m.y)
    if m.get_type() == "MISSION_ITEM_INT":
        if m.frame in GLOBAL_FRAMES:
            x, y = x / 1e7, y / 1e7
        elif m.frame != MISSION_FRAME:
            x, y = x / 1e4, y / 1e4
    return Item(seq=m.seq, frame=m.frame, command=m.command, current=m.current,
                autocontinue=m.autocontinue, param1=m.param1, param2=m.param2,
                param3=m.param3, param4=m.param4, x=x, y=y, z=m.z)


def differences(sent: list[Item], got: list[Item], legacy: bool) -> list[str]:
    """Field-by-field differences between what was uploaded and what came back, compared in
    the wire representation (float32 bits; int32 x/y for MISSION_ITEM_INT)."""
    out = []
    if len(sent) != len(got):
        out.append(f"count: sent {len(sent)}, got {len(got)}")
    for a, b in zip(sent, got):
        pairs = [("seq", a.seq, b.seq), ("frame", a.frame, b.frame),
                 ("command", a.command, b.command),
                 ("autocontinue", a.autocontinue, b.autocontinue)]
        for name in ("param1", "param2", "param3", "param4", "z"):
            pairs.append((name, f32(getattr(a, name)), f32(getattr(b, name))))
        if legacy:
            pairs += [("x", f32(a.x), f32(b.x)), ("y", f32(a.y), f32(b.y))]
        else:
            pairs += [("x,y", a.int_xy(), b.int_xy())]
        for name, va, vb in pairs:
            if va != vb:
                out.append(f"seq {a.seq} {name}: sent {_show(va)}, got {_show(vb)}")
    return out


def _show(v):
    if isinstance(v, bytes):
        return f"{struct.unpack('<f', v)[0]!r} (0x{v[::-1].hex()})"
    return repr(v)


def as_sent(items: list[Item], legacy: bool) -> list[Item]:
    """Items as the autopilot receives them (float32 x/y for legacy, int32 for ITEM_INT)."""
    out = []
    for it in items:
        if legacy:
            x, y = struct.unpack("<ff", struct.pack("<ff", it.x, it.y))
            out.append(replace(it, x=x, y=y))
        else:
            out.append(it)
    return out
