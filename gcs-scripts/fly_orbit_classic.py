#!/usr/bin/env python3
"""Fly the paper's orbit (§4.3) with the classic asyncio MAVSDK-Python API (`System()`).

Usage:
    python gcs-scripts/fly_orbit_classic.py [--connect udpin://127.0.0.1:14540] [--turns 6]
                                            [--timeout 600] [--mavsdk-server HOST:PORT]

The same flight as fly_orbit.py (MAVSDK 4.1's native binding), written the way most
MAVSDK-Python scripts are: `drone = System(...)`, `await drone.connect()`, plugins as
`drone.mission_raw`, `drone.action`, and telemetry read with `async for`. That API is pip
`mavsdk-grpc` (imported as `mavsdk_grpc`, see mambo_gcs.classic_link): the script starts
its bundled mavsdk_server on a free gRPC port, or uses a running one (--mavsdk-server).

The mission is three raw items: NAV_TAKEOFF to 1 m, NAV_LOITER_TURNS `--turns` turns of
radius 0.5 m clockwise about a centre 0.5 m north of home, NAV_LAND at home
(mambo_gcs.paper_flights). The script uploads it, arms, calls start_mission()
(DO_SET_MODE 4/4), prints progress once a second and waits until is_mission_finished() is
true and in_air() is false.

Functions (orbit_items, fly) are importable; fly is a coroutine.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from mavsdk_grpc.mission_raw import MissionItem

from mambo_gcs import classic_link
from mambo_gcs.paper_flights import ALT_M, ORBIT_CENTRE_NE_M, ORBIT_RADIUS_M, mission_raw_orbit


def orbit_items(turns: float = 6, radius: float = ORBIT_RADIUS_M, alt: float = ALT_M,
                centre: tuple[float, float] = ORBIT_CENTRE_NE_M) -> list[MissionItem]:
    """TAKEOFF, LOITER_TURNS (p3 +radius = clockwise) about `centre`, LAND at home."""
    return [MissionItem(**fields) for fields in mission_raw_orbit(turns, radius, alt, centre)]


async def fly(drone, items, timeout: float = 600.0, log=print) -> dict:
    """Upload, arm, start; wait until the mission is finished and the vehicle on the ground."""
    await drone.mission_raw.upload_mission(items)
    log(f"uploaded {len(items)} raw mission items")
    async with classic_link.watching(drone, drone.mission_raw.mission_progress) as tel:
        await classic_link.wait_until("a position estimate", tel.has_position, 30)
        t0 = time.monotonic()
        await drone.action.arm()
        log("armed")
        await drone.mission_raw.start_mission()
        log("mission started")

        async def done() -> bool:
            # Telemetry rates are wall-clock: at a high --speed, in_air() may be true only
            # briefly; "landed" means "was seen flying, now is not".
            return (tel.seen_in_air and tel.in_air is False
                    and await drone.mission_raw.is_mission_finished())

        def progress():
            pos, mode = tel.position, tel.flight_mode
            log(f"  item {tel.current_item()}  mode {getattr(mode, 'name', mode)}  "
                f"{pos.latitude_deg:.7f}, {pos.longitude_deg:.7f}  rel alt "
                f"{pos.relative_altitude_m:.2f} m  in_air {tel.in_air}")

        await classic_link.wait_until("is_mission_finished(), in_air() seen true, then false",
                                      done, timeout, progress=progress)
        finished = await drone.mission_raw.is_mission_finished()
        seconds = time.monotonic() - t0
        p = tel.progress
        out = {
            "seconds": seconds,
            "progress": (p.current, p.total) if p is not None else None,
            "finished": finished,
            "in_air": tel.in_air,
            "seen_in_air": tel.seen_in_air,
            "track": list(tel.track),
            "max_rel_alt": max((alt for *_, alt in tel.track), default=-math.inf),
        }
    log(f"mission finished and landed after {seconds:.1f} s "
        f"(progress {out['progress'][0]}/{out['progress'][1]}, "
        f"highest {out['max_rel_alt']:.2f} m)")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--turns", type=float, default=6, help="orbit turns (default 6)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds for the flight")

    async def flight(drone, args):
        await fly(drone, orbit_items(args.turns), args.timeout)

    return classic_link.run_main("fly_orbit_classic", ap, flight, argv)


if __name__ == "__main__":
    sys.exit(main())
