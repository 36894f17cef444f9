#!/usr/bin/env python3
"""Fly the paper's orbit (§4.3) with MAVSDK 4.1.0's MissionRaw plugin.

Usage:
    python gcs-scripts/fly_orbit.py [--connect udpin://127.0.0.1:14540] [--turns 6]
                                    [--timeout 600]

The mission is three raw items (a MAVSDK Mission can carry no LOITER_TURNS):
  0 NAV_TAKEOFF (22) to 1 m relative altitude above home,
  1 NAV_LOITER_TURNS (18): `--turns` turns (param1), radius 0.5 m clockwise (param3 = +0.5)
    around a centre 0.5 m north of home at 1 m, so the circle passes through home,
  2 NAV_LAND (21) at home,
all in frame 6 (GLOBAL_RELATIVE_ALT_INT, lat/lon * 1e7). The script uploads it, arms, calls
start_mission() (DO_SET_MODE 4/4), prints progress once a second and waits until
is_mission_finished() is true and in_air() is false.

Functions (orbit_items, fly) are importable; the classic-API twin is fly_orbit_classic.py.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.telemetry import Telemetry

from mambo_gcs import mavsdk_link
from mambo_gcs.paper_flights import (ALT_M, ORBIT_CENTRE_NE_M, ORBIT_RADIUS_M,
                                     mission_raw_orbit)

CENTRE_NORTH_M = ORBIT_CENTRE_NE_M[0]
RADIUS_M = ORBIT_RADIUS_M


def orbit_items(turns: float = 6, radius: float = RADIUS_M, alt: float = ALT_M,
                centre: tuple[float, float] = ORBIT_CENTRE_NE_M) -> list[MissionItem]:
    """TAKEOFF, LOITER_TURNS (p1 turns, p3 +radius = clockwise, -radius = anticlockwise)
    about `centre` (north, east metres from home), LAND at home."""
    return [MissionItem(**fields) for fields in mission_raw_orbit(turns, radius, alt, centre)]


def fly(system, items, timeout: float = 600.0, log=print) -> dict:
    """Upload, arm, start; wait until the mission is finished and the vehicle on the ground."""
    action, mission, telemetry = Action(system), MissionRaw(system), Telemetry(system)
    out = {"max_rel_alt": -math.inf, "seen_in_air": False, "track": []}
    mission.upload_mission(items)
    log(f"uploaded {len(items)} raw mission items")
    mavsdk_link.wait_for("a position estimate", lambda: math.isfinite(
        telemetry.position().latitude_deg), 30)
    t0 = time.monotonic()
    action.arm()
    log("armed")
    mission.start_mission()
    log("mission started")

    def done():
        pos = telemetry.position()
        if math.isfinite(pos.relative_altitude_m):
            out["max_rel_alt"] = max(out["max_rel_alt"], pos.relative_altitude_m)
            out["track"].append((mission.mission_progress().current, pos.latitude_deg,
                                 pos.longitude_deg, pos.relative_altitude_m))
        # Telemetry rates are wall-clock: at a high --speed, MAVSDK may see in_air() true
        # only briefly; "landed" means "was seen flying, now is not".
        flying = telemetry.in_air()
        out["seen_in_air"] |= flying
        return mission.is_mission_finished() and out["seen_in_air"] and not flying

    def progress():
        p, pos = mission.mission_progress(), telemetry.position()
        log(f"  item {p.current}/{p.total}  mode {telemetry.flight_mode().name}  "
            f"{pos.latitude_deg:.7f}, {pos.longitude_deg:.7f}  rel alt "
            f"{pos.relative_altitude_m:.2f} m  in_air {telemetry.in_air()}")

    mavsdk_link.wait_for("is_mission_finished(), in_air() seen true, then false", done, timeout,
                         progress=progress)
    out["seconds"] = time.monotonic() - t0
    p = mission.mission_progress()
    out["progress"] = (p.current, p.total)
    out["finished"] = mission.is_mission_finished()
    out["in_air"] = telemetry.in_air()
    log(f"mission finished and landed after {out['seconds']:.1f} s "
        f"(progress {p.current}/{p.total}, highest {out['max_rel_alt']:.2f} m)")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default=mavsdk_link.DEFAULT_URL)
    ap.add_argument("--turns", type=float, default=6, help="orbit turns (default 6)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds for the flight")
    ap.add_argument("--verbose", action="store_true", help="keep MAVSDK's own log lines")
    args = ap.parse_args(argv)
    if not args.verbose:
        mavsdk_link.quiet_mavsdk_logs()
    try:
        connection = mavsdk_link.connect(args.connect, min(args.timeout, 30.0))
    except mavsdk_link.FlightError as e:
        print(f"fly_orbit: {e}", file=sys.stderr)
        return 1
    try:
        with connection as system:
            fly(system, orbit_items(args.turns), args.timeout)
    except Exception as e:  # MissionRawError, ActionError, FlightError
        print(f"fly_orbit: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
