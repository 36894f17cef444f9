"""Fence and rally plans over the wire with pymavlink (at --speed max): a mission leg
through an exclusion polygon, a first waypoint beyond MIS_DIST_1WP (10 km, and latitude 0)
are refused at upload with a STATUSTEXT saying why; a DO_REPOSITION outside the inclusion
circle is DENIED; with RTL_TYPE 3 a Return lands at the rally point when it is the closest
of home and the rally points."""

from __future__ import annotations

import math
import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from mambo_gcs import mission as um
from mambo_gcs.geo import HOME_ALT_AMSL_M, global_to_ned, ned_to_global
from mambo_gcs.mission import Item, MissionRefused

REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
MISSION_FRAME = mavlink.MAV_FRAME_MISSION


def at(seq: int, command: int, n: float, e: float, z: float, p1: float = 0.0) -> Item:
    lat, lon = ned_to_global(n, e)
    return Item(seq, REL, command, 0, 1, p1, 0.0, 0.0, math.nan, lat, lon, z)


FENCE = [
    # Inclusion circle of 5 m about home.
    at(0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0.0, 0.0, 0.0, p1=5.0),
    # An exclusion square from 2 to 3 m north, 0.5 m either side of the meridian.
    at(1, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, 2.0, -0.5, 0.0, p1=4),
    at(2, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, 2.0, 0.5, 0.0, p1=4),
    at(3, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, 3.0, 0.5, 0.0, p1=4),
    at(4, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, 3.0, -0.5, 0.0, p1=4),
]
RALLY = [at(0, mavlink.MAV_CMD_NAV_RALLY_POINT, 3.0, 3.0, 0.0)]


def refused(master, items) -> tuple[str, str]:
    """Upload `items` (expected refused): the result's name and the last STATUSTEXT."""
    master.messages.pop("STATUSTEXT", None)
    with pytest.raises(MissionRefused) as e:
        um.upload(master, items, timeout=10)
    text = master.messages.get("STATUSTEXT")
    return um.result_name(e.value.result), text.text if text else ""


def command(master, cmd: int, *p: float, timeout: float = 5.0) -> tuple[int, list[str]]:
    """COMMAND_LONG `cmd` with params `p` (7, NaN-padded): its result and the texts before."""
    params = list(p) + [math.nan] * (7 - len(p))
    master.mav.command_long_send(master.target_system, 1, cmd, 0, *params)
    texts, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = master.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.5)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
        elif m.command == cmd:
            return m.result, texts
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def arm(master, timeout: float = 15.0) -> None:
    """Arm, retrying while the estimate is not valid yet (TEMPORARILY_REJECTED)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        result, texts = command(master, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if result == mavlink.MAV_RESULT_ACCEPTED:
            return
        assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED, (result, texts)
        time.sleep(0.2)
    raise AssertionError("never armed")


def local_position(master, timeout: float = 5.0):
    m = master.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=timeout)
    assert m is not None, "no LOCAL_POSITION_NED"
    return m


def wait(master, predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate(local_position(master)):
            return
    raise AssertionError(f"timed out waiting for {what}")


def test_fence_and_rally_plans_are_enforced_and_used_by_return(sitl):
    mav = sitl.mav
    um.upload(mav, FENCE, mission_type=mavlink.MAV_MISSION_TYPE_FENCE, timeout=10)
    um.upload(mav, RALLY, mission_type=mavlink.MAV_MISSION_TYPE_RALLY, timeout=10)
    takeoff = at(0, mavlink.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 1.0)
    # A leg through the exclusion square: both ends inside the circle, the leg is not.
    through = [takeoff, at(1, mavlink.MAV_CMD_NAV_WAYPOINT, 4.0, 0.0, 1.0)]
    assert refused(mav, through) == ("MAV_MISSION_INVALID_PARAM5_X",
                                     "Item 1 refused: leg hits exclusion zone 2")
    # A first waypoint 10 km away, and one at latitude 0 (a client bug).
    far = [takeoff, at(1, mavlink.MAV_CMD_NAV_WAYPOINT, 10_000.0, 0.0, 1.0)]
    assert refused(mav, far) == ("MAV_MISSION_INVALID_PARAM5_X",
                                 "Item 1 refused: 10 km > MIS_DIST_1WP 900")
    zero = [takeoff, Item(1, REL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 0.0, 0.0, 1.0)]
    code, text = refused(mav, zero)
    assert code == "MAV_MISSION_INVALID_PARAM5_X" and text.endswith("km > MIS_DIST_1WP 900"), text
    # The closest of home and the rally points.
    # PX4's bytewise encoding: an INT32's bytes in the float field.
    as_float = struct.unpack("<f", struct.pack("<i", 3))[0]
    mav.mav.param_set_send(mav.target_system, 1, b"RTL_TYPE", as_float,
                           mavlink.MAV_PARAM_TYPE_INT32)
    echo = mav.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
    assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 3
    arm(mav)
    result, _ = command(mav, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan,
                        math.nan, HOME_ALT_AMSL_M + 1.0)
    assert result == mavlink.MAV_RESULT_ACCEPTED
    wait(mav, lambda m: -m.z > 0.95, 60, "the take-off")

    def reposition(n: float, e: float):
        lat, lon = ned_to_global(n, e)
        return command(mav, mavlink.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon,
                       HOME_ALT_AMSL_M + 1.0)

    # Outside the 5 m inclusion circle: DENIED, said.
    result, texts = reposition(7.0, 0.0)
    assert result == mavlink.MAV_RESULT_DENIED, texts
    assert any("fence" in t.lower() for t in texts), texts
    # Inside, east of home; then Return: the rally point (3.2 m away) is closer than home (4 m).
    assert reposition(0.0, 4.0)[0] == mavlink.MAV_RESULT_ACCEPTED
    wait(mav, lambda m: math.hypot(m.x, m.y - 4.0) < 0.2, 60, "the reposition")
    assert command(mav, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)[0] == mavlink.MAV_RESULT_ACCEPTED
    wait(mav, lambda m: -m.z < 0.05 and math.hypot(m.vx, m.vy) < 0.05
         and math.hypot(m.x - 3.0, m.y - 3.0) < 0.5, 120, "a landing at the rally point")
    p = local_position(mav)
    assert math.hypot(p.x - 3.0, p.y - 3.0) < 0.3, (p.x, p.y)


def test_return_with_rtl_type_2_flies_the_mission_landing_after_do_land_start(sitl):
    mav = sitl.mav
    land_start = Item(2, MISSION_FRAME, mavlink.MAV_CMD_DO_LAND_START, 0, 1,
                      0, 0, 0, 0, 0.0, 0.0, 0.0)
    land = at(4, mavlink.MAV_CMD_NAV_LAND, -2.0, -3.0, 0.0)
    mission = [
        at(0, mavlink.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 1.0),
        at(1, mavlink.MAV_CMD_NAV_WAYPOINT, 2.0, 0.0, 1.0, p1=1200.0),  # hold 20 min there
        land_start,
        at(3, mavlink.MAV_CMD_NAV_WAYPOINT, -2.0, -2.0, 1.0),
        land,
    ]
    um.upload(mav, mission, timeout=10)
    as_float = struct.unpack("<f", struct.pack("<i", 2))[0]
    mav.mav.param_set_send(mav.target_system, 1, b"RTL_TYPE", as_float,
                           mavlink.MAV_PARAM_TYPE_INT32)
    assert mav.recv_match(type="PARAM_VALUE", blocking=True, timeout=5) is not None
    arm(mav)
    assert command(mav, mavlink.MAV_CMD_MISSION_START, 0, 0)[0] == mavlink.MAV_RESULT_ACCEPTED
    wait(mav, lambda m: math.hypot(m.x - 2.0, m.y) < 0.2, 60, "the first waypoint")
    # Return while the mission holds there: it flies the mission's landing, items 3 and 4.
    result, texts = command(mav, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert result == mavlink.MAV_RESULT_ACCEPTED
    reached, deadline = [], time.monotonic() + 120
    while time.monotonic() < deadline:
        m = mav.recv_match(type=["MISSION_ITEM_REACHED", "HEARTBEAT", "STATUSTEXT"],
                           blocking=True, timeout=1)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
        elif m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif m.get_srcSystem() == mav.target_system and not (
                m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) and 4 in reached:
            break
    assert "return: flying the mission landing" in texts, texts
    assert reached[-2:] == [3, 4], reached
    p = local_position(mav)
    assert math.hypot(p.x + 2.0, p.y + 3.0) < 0.3, (p.x, p.y)
