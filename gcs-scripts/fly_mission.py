#!/usr/bin/env python3
"""Fly a mission file with pymavlink alone: upload, Mission mode, arm, wait for the end.

Usage:
    python gcs-scripts/fly_mission.py FILE [--connect udpin:127.0.0.1:14550] [--timeout 600]

FILE is a QGC WPL 110 or QGroundControl .plan mission (see upload_mission.py), for example
config/missions/orbit.waypoints (the paper's orbit: take off to 1 m, NAV_LOITER_TURNS of
radius 0.5 m clockwise, land). The script uploads it, switches to Mission mode
(pymavlink's set_mode("MISSION"): DO_SET_MODE 4/4 with PX4 identity), arms, then prints each
MISSION_ITEM_REACHED and waits until MISSION_CURRENT says COMPLETE and the HEARTBEAT says
disarmed (the vehicle disarms itself 2 s after the landing).

The function fly(master, items, timeout) is importable; it returns what it saw.
"""

from __future__ import annotations

import argparse
import sys
import time

from mambo_gcs import mission as um
from mambo_gcs.pymavlink_link import LinkError, connect, mavlink

MISSION_STATE_COMPLETE = 5


def _armed(hb) -> bool:
    return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def fly(master, items, timeout: float = 600.0, log=print) -> dict:
    """Upload `items`, start the mission and wait until it is complete and disarmed."""
    um.upload(master, items, timeout=min(timeout, 30.0))
    log(f"uploaded {len(items)} items")
    ts = master.target_system
    master.mav.command_long_send(ts, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                 mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4, 0, 0, 0, 0)
    deadline = time.monotonic() + timeout
    seen = {"reached": [], "armed": False, "state": None, "complete": False}
    arm_sent = 0.0
    while time.monotonic() < deadline:
        # Arm (again, every second, while the estimator is still initialising).
        if not seen["armed"] and time.monotonic() - arm_sent > 1.0:
            master.mav.command_long_send(ts, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                         1, 0, 0, 0, 0, 0, 0)
            arm_sent = time.monotonic()
        m = master.recv_match(type=["HEARTBEAT", "MISSION_ITEM_REACHED", "MISSION_CURRENT",
                                    "STATUSTEXT"], blocking=True, timeout=0.5)
        if m is None or m.get_srcSystem() != ts:
            continue
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.type != mavlink.MAV_TYPE_GCS:
            armed = _armed(m)
            if armed and not seen["armed"]:
                log("armed")
            if seen["armed"] and not armed and seen["complete"]:
                log("landed and disarmed")
                return seen
            seen["armed"] |= armed
        elif kind == "MISSION_ITEM_REACHED":
            if m.seq not in seen["reached"]:
                seen["reached"].append(m.seq)
                log(f"item {m.seq} reached")
        elif kind == "MISSION_CURRENT":
            seen["state"] = getattr(m, "mission_state", None)
            seen["complete"] |= seen["state"] == MISSION_STATE_COMPLETE
        elif kind == "STATUSTEXT":
            log(f"vehicle: {m.text}")
    raise um.MissionError(f"the mission did not end within {timeout} s: {seen}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="QGC WPL 110 or QGroundControl .plan file")
    ap.add_argument("--connect", default="udpin:127.0.0.1:14550")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds for the flight")
    args = ap.parse_args(argv)
    try:
        items = um.load_mission(args.file)
        with connect(args.connect, min(args.timeout, 30.0)) as master:
            fly(master, items, args.timeout)
    except (OSError, ValueError, LinkError, um.MissionError) as e:
        print(f"fly_mission: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
