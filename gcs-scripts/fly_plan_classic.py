#!/usr/bin/env python3
"""Fly a QGroundControl .plan as a PX4 SITL user does with the classic asyncio MAVSDK API:
`mission_raw.import_qgroundcontrol_mission`, `mission_raw.upload_mission`, arm,
`mission_raw.start_mission`, then wait for the end of the mission and the landing.

Usage:
    python gcs-scripts/fly_plan_classic.py [PLAN] [--connect udpin://127.0.0.1:14540]
                                           [--timeout 300] [--mavsdk-server HOST:PORT]

PLAN defaults to config/missions/px4_items.plan: take-off, waypoints, CONDITION_YAW,
DO_JUMP (twice), IMAGE_START_CAPTURE (the Mambo has no camera: said and flown past),
DO_SET_ROI_LOCATION, a waypoint held facing the ROI, LOITER_TIME, DO_SET_ROI_NONE and RTL,
sized for the Mambo. The mission ends with the RTL's landing, so the script waits for the
vehicle to be on the ground and disarmed instead of landing it.

Prints (and `fly` returns) the mission progress, is_mission_finished(), every STATUSTEXT
the autopilot sent, and the wall times. `fly` is a coroutine, importable.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
import time

from mambo_gcs import classic_link

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_PLAN = os.path.join(HERE, "..", "config", "missions", "px4_items.plan")


async def fly(drone, plan_path: str, timeout: float = 300.0, log=print) -> dict:
    """Import `plan_path`, upload it, arm, start, wait until the mission is finished and
    the vehicle has landed and disarmed. Returns what was observed."""
    imported = await drone.mission_raw.import_qgroundcontrol_mission(os.path.abspath(plan_path))
    items = imported.mission_items
    # The plan's geofence and rally points first (the mission is checked against the fence).
    if imported.geofence_items:
        await drone.mission_raw.upload_geofence(imported.geofence_items)
    if imported.rally_items:
        await drone.mission_raw.upload_rally_points(imported.rally_items)
    await drone.mission_raw.upload_mission(items)
    log(f"uploaded {len(items)} items, {len(imported.geofence_items)} fence items and "
        f"{len(imported.rally_items)} rally points from {os.path.basename(plan_path)}")
    texts: list[str] = []

    async def follow_texts():
        async for s in drone.telemetry.status_text():
            texts.append(s.text)
            log(f"  [{s.type.name}] {s.text}")

    out: dict = {"items": len(items), "fence_items": len(imported.geofence_items),
                 "rally_items": len(imported.rally_items), "texts": texts}
    text_task = asyncio.create_task(follow_texts())
    try:
        async with classic_link.watching(drone, drone.mission_raw.mission_progress) as tel:
            await classic_link.wait_until("a position estimate", tel.has_position, 30)
            t0 = time.monotonic()
            await drone.action.arm()
            await drone.mission_raw.start_mission()
            log("armed, mission started")

            def progress():
                p = tel.progress
                log(f"  item {tel.current_item()}/{p.total if p else '?'}  "
                    f"rel alt {tel.position.relative_altitude_m:.2f} m  in_air {tel.in_air}")

            def finished() -> bool:
                p = tel.progress
                return p is not None and p.total > 0 and p.current >= p.total

            await classic_link.wait_until("the mission's end", finished, timeout,
                                          progress=progress)
            out["mission_s"] = time.monotonic() - t0
            out["progress"] = (tel.progress.current, tel.progress.total)
            out["is_mission_finished"] = await drone.mission_raw.is_mission_finished()
            await classic_link.wait_until(
                "landed and disarmed", lambda: tel.seen_in_air and tel.in_air is False
                and tel.armed is False, timeout, progress=progress)
            out["landed_s"] = time.monotonic() - t0
            pos = tel.position
            out["final_position"] = (pos.latitude_deg, pos.longitude_deg,
                                     pos.relative_altitude_m)
    finally:
        text_task.cancel()
        await asyncio.gather(text_task, return_exceptions=True)
    log(f"mission finished after {out['mission_s']:.1f} s, landed after {out['landed_s']:.1f} s"
        f" (progress {out['progress']}, is_mission_finished {out['is_mission_finished']})")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plan", nargs="?", default=DEFAULT_PLAN, help="QGroundControl .plan file")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per phase")

    async def flight(drone, args):
        await fly(drone, args.plan, args.timeout)

    return classic_link.run_main("fly_plan_classic", ap, flight, argv)


if __name__ == "__main__":
    sys.exit(main())
