#!/usr/bin/env python3
"""Fly the paper's square (§4.3) with the classic asyncio MAVSDK-Python API (`System()`).

Usage:
    python gcs-scripts/fly_square_classic.py [--connect udpin://127.0.0.1:14540] [--side 1.5]
                                             [--alt 1.0] [--timeout 300]
                                             [--mavsdk-server HOST:PORT]

The same flight as fly_square.py (MAVSDK 4.1's native binding), in the classic API of pip
`mavsdk-grpc` (imported as `mavsdk_grpc`, see mambo_gcs.classic_link): `System()`, the
Mission plugin as `drone.mission`, telemetry read with `async for`. The square is 1.5 m x
1.5 m at 1 m relative altitude, acceptance radius 0.2 m, not fly-through
(mambo_gcs.paper_flights); return-to-launch after the mission is off.

The script uploads the MissionPlan, arms, calls start_mission() (DO_SET_MODE 4/4), waits for
is_mission_finished(), then action.land() and waits until in_air() is false. The autopilot
takes off to MIS_TAKEOFF_ALT by itself when a mission starts on the ground.

Functions (square_plan, fly) are importable; fly is a coroutine.
"""

from __future__ import annotations

import argparse
import sys
import time

from mavsdk_grpc.mission import MissionItem, MissionPlan

from mambo_gcs import classic_link
from mambo_gcs.paper_flights import square_mission_fields


def square_plan(side: float = 1.5, alt: float = 1.0, accept: float = 0.2) -> MissionPlan:
    """The square as a classic MissionPlan (5 NAV_WAYPOINTs in GLOBAL_RELATIVE_ALT)."""
    return MissionPlan([
        MissionItem(**fields, camera_action=MissionItem.CameraAction.NONE,
                    vehicle_action=MissionItem.VehicleAction.NONE)
        for fields in square_mission_fields(side, alt, accept)])


async def fly(drone, plan: MissionPlan, timeout: float = 300.0, log=print) -> dict:
    """Upload, arm, start, wait for the end of the mission, land, wait on the ground.
    Returns what was observed (times in wall seconds, the final progress and states)."""
    await drone.mission.set_return_to_launch_after_mission(False)
    await drone.mission.upload_mission(plan)
    log(f"uploaded {len(plan.mission_items)} mission items")
    out = {}
    async with classic_link.watching(drone, drone.mission.mission_progress) as tel:
        await classic_link.wait_until("a position estimate", tel.has_position, 30)
        t0 = time.monotonic()
        await drone.action.arm()
        log("armed")
        await drone.mission.start_mission()
        log("mission started")

        def progress():
            p, mode = tel.progress, tel.flight_mode
            log(f"  item {tel.current_item()}/{p.total if p else '?'}  "
                f"mode {getattr(mode, 'name', mode)}  "
                f"rel alt {tel.position.relative_altitude_m:.2f} m  in_air {tel.in_air}")

        await classic_link.wait_until("is_mission_finished()", drone.mission.is_mission_finished,
                                      timeout, progress=progress)
        out["mission_s"] = time.monotonic() - t0
        out["finished"] = await drone.mission.is_mission_finished()
        p = tel.progress
        out["progress"] = (p.current, p.total) if p is not None else None
        log(f"mission finished after {out['mission_s']:.1f} s (progress {out['progress']})")
        await drone.action.land()
        log("landing")
        # in_air() comes at 1 Hz of wall time: "landed" means "was flying, now is not".
        await classic_link.wait_until("in_air() true, then false",
                                      lambda: tel.seen_in_air and tel.in_air is False, timeout,
                                      progress=progress)
        out["landed_s"] = time.monotonic() - t0
        out["in_air"] = tel.in_air
        out["seen_in_air"] = tel.seen_in_air
        pos = tel.position
        out["final_position"] = (pos.latitude_deg, pos.longitude_deg, pos.relative_altitude_m)
    log(f"on the ground after {out['landed_s']:.1f} s at {pos.latitude_deg:.7f}, "
        f"{pos.longitude_deg:.7f}, rel alt {pos.relative_altitude_m:.2f} m")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--side", type=float, default=1.5, help="square side, m")
    ap.add_argument("--alt", type=float, default=1.0, help="relative altitude, m")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per phase")

    async def flight(drone, args):
        await fly(drone, square_plan(args.side, args.alt), args.timeout)

    return classic_link.run_main("fly_square_classic", ap, flight, argv)


if __name__ == "__main__":
    sys.exit(main())
