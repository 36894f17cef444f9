#!/usr/bin/env python3
"""Fly the paper's square (§4.3) with MAVSDK 4.1.0's Mission plugin.

Usage:
    python gcs-scripts/fly_square.py [--connect udpin://127.0.0.1:14540] [--side 1.5]
                                     [--alt 1.0] [--timeout 300]

The square is 1.5 m x 1.5 m at 1 m relative altitude: (0,0) -> (1.5,0) -> (1.5,1.5) ->
(0,1.5) -> (0,0) north/east metres from home, acceptance radius 0.2 m, not fly-through
(MAVSDK then holds 0.5 s at each corner). Return-to-launch after the mission is off.

The script uploads the MissionPlan, arms, calls start_mission() (DO_SET_MODE 4/4), waits for
is_mission_finished(), then Action.land() and waits until in_air() is false.

MAVSDK's Mission plugin inserts no takeoff item: the autopilot takes off to MIS_TAKEOFF_ALT
by itself when a mission starts on the ground (PX4 does the same).

Functions (square_plan, fly) are importable; the classic-API twin is fly_square_classic.py.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
from mavsdk.plugins.telemetry import Telemetry

from mambo_gcs import mavsdk_link
from mambo_gcs.paper_flights import square_mission_fields


def square_plan(side: float = 1.5, alt: float = 1.0, accept: float = 0.2) -> MissionPlan:
    """The square as a MAVSDK MissionPlan (5 NAV_WAYPOINTs in GLOBAL_RELATIVE_ALT)."""
    return MissionPlan([
        MissionItem(**fields, camera_action=MissionItem.CameraAction.NONE,
                    vehicle_action=MissionItem.VehicleAction.NONE)
        for fields in square_mission_fields(side, alt, accept)])


def fly(system, plan: MissionPlan, timeout: float = 300.0, log=print) -> dict:
    """Upload, arm, start, wait for the end of the mission, land, wait on the ground.
    Returns what was observed (times in wall seconds, the final progress and states)."""
    action, mission, telemetry = Action(system), Mission(system), Telemetry(system)
    out = {}
    mission.set_return_to_launch_after_mission(False)
    mission.upload_mission(plan)
    log(f"uploaded {len(plan.mission_items)} mission items")
    mavsdk_link.wait_for("a position estimate", lambda: math.isfinite(
        telemetry.position().latitude_deg), 30)
    t0 = time.monotonic()
    action.arm()
    log("armed")
    mission.start_mission()
    log("mission started")

    out["seen_in_air"] = False

    def in_air() -> bool:
        # Telemetry rates are wall-clock: at a high --speed, MAVSDK may see in_air() true
        # only briefly; remember that it did, so "landed" means "was flying, now is not".
        flying = telemetry.in_air()
        out["seen_in_air"] |= flying
        return flying

    def finished() -> bool:
        in_air()
        return mission.is_mission_finished()

    def progress():
        p, pos = mission.mission_progress(), telemetry.position()
        log(f"  item {p.current}/{p.total}  mode {telemetry.flight_mode().name}  "
            f"rel alt {pos.relative_altitude_m:.2f} m  in_air {telemetry.in_air()}")

    mavsdk_link.wait_for("is_mission_finished()", finished, timeout,
                         progress=progress)
    out["mission_s"] = time.monotonic() - t0
    p = mission.mission_progress()
    out["progress"] = (p.current, p.total)
    out["finished"] = mission.is_mission_finished()
    log(f"mission finished after {out['mission_s']:.1f} s (progress {p.current}/{p.total})")
    action.land()
    log("landing")
    mavsdk_link.wait_for("in_air() true, then false", lambda: not in_air() and out["seen_in_air"],
                         timeout,
                         progress=progress)
    out["landed_s"] = time.monotonic() - t0
    out["in_air"] = telemetry.in_air()
    pos = telemetry.position()
    out["final_position"] = (pos.latitude_deg, pos.longitude_deg, pos.relative_altitude_m)
    log(f"on the ground after {out['landed_s']:.1f} s at {pos.latitude_deg:.7f}, "
        f"{pos.longitude_deg:.7f}, rel alt {pos.relative_altitude_m:.2f} m")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default=mavsdk_link.DEFAULT_URL)
    ap.add_argument("--side", type=float, default=1.5, help="square side, m")
    ap.add_argument("--alt", type=float, default=1.0, help="relative altitude, m")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per phase")
    ap.add_argument("--verbose", action="store_true", help="keep MAVSDK's own log lines")
    args = ap.parse_args(argv)
    if not args.verbose:
        mavsdk_link.quiet_mavsdk_logs()
    try:
        connection = mavsdk_link.connect(args.connect, min(args.timeout, 30.0))
    except mavsdk_link.FlightError as e:
        print(f"fly_square: {e}", file=sys.stderr)
        return 1
    try:
        with connection as system:
            fly(system, square_plan(args.side, args.alt), args.timeout)
    except Exception as e:  # MissionError, ActionError, FlightError
        print(f"fly_square: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
