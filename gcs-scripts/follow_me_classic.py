#!/usr/bin/env python3
"""MAVSDK's Follow Me example flow in the classic asyncio API (`from mavsdk import System`,
here the pip package `mavsdk-grpc` 4.0.5 as `mavsdk_grpc`, see mambo_gcs.classic_link),
against the Mambo.

Usage:
    python gcs-scripts/follow_me_classic.py [--connect udpin://127.0.0.1:14540]
                                            [--walk-s 10] [--time-scale 1] [--timeout 120]
                                            [--mavsdk-server HOST:PORT]

The flow: set_config (height 8 m, MAVSDK's minimum, distance 3 m, behind the target),
arm, take off, follow_me.start() (PX4's AUTO.FOLLOW_TARGET) with the "user" standing at
home until the vehicle is at 8 m, then the user walks east at 0.5 m/s for --walk-s seconds
of vehicle time (wall time x --time-scale), its location given with set_target_location()
five times a second (MAVSDK forwards it as FOLLOW_TARGET at 1 Hz), stops, and 8 s later
follow_me.stop() (Hold) and a landing. The FLW_TGT_* parameters are read back after
set_config.

Prints (and `fly` returns) the parameters, is_active(), where the walk ended and where
the vehicle was 8 s later, and the wall time. `fly` is a coroutine.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time

from mavsdk_grpc.follow_me import Config, TargetLocation

from mambo_gcs import classic_link
from mambo_gcs.geo import HOME_ALT_AMSL_M, ned_to_global

WALK_M_S = 0.5


def target_at(walked_m: float) -> TargetLocation:
    """The walker `walked_m` east of home, moving east at WALK_M_S."""
    lat, lon = ned_to_global(0.0, walked_m)
    return TargetLocation(lat, lon, HOME_ALT_AMSL_M, 0.0, WALK_M_S, 0.0)


async def fly(drone, walk_s: float = 10.0, time_scale: float = 1.0, timeout: float = 120.0,
              log=print) -> dict:
    """The flow; `time_scale` is vehicle seconds per wall second (`sitl up --speed`), so
    that the walk is `walk_s` of vehicle time."""
    out: dict = {}
    config = Config(8.0, 3.0, 0.1, Config.FollowAltitudeMode.CONSTANT, 5.0, 180.0)
    await drone.follow_me.set_config(config)
    params = {}
    for name in ("FLW_TGT_HT", "FLW_TGT_DST", "FLW_TGT_FA", "FLW_TGT_RS", "FLW_TGT_MAX_VEL"):
        params[name] = await drone.param.get_param_float(name)
    params["FLW_TGT_ALT_M"] = await drone.param.get_param_int("FLW_TGT_ALT_M")
    out["params"] = params
    log(f"config set: {params}")
    async with classic_link.watching(drone) as tel:
        await classic_link.wait_until("a position estimate", tel.has_position, 30)
        t0 = time.monotonic()
        await drone.action.arm()
        await drone.action.takeoff()
        await classic_link.wait_until("in the air", lambda: tel.in_air, timeout)
        await drone.follow_me.start()
        # MAVSDK takes Follow Me as active once a heartbeat shows the mode.
        active = {"yes": False}

        async def poll_active():
            active["yes"] = await drone.follow_me.is_active()
            return active["yes"]

        deadline = time.monotonic() + timeout
        while not await poll_active():
            if time.monotonic() > deadline:
                raise TimeoutError("Follow Me never became active")
            await asyncio.sleep(0.1)
        await drone.follow_me.set_target_location(target_at(0.0))
        # Climb to FLW_TGT_HT behind the standing walker.
        deadline = time.monotonic() + timeout
        while tel.position.relative_altitude_m < 7.5:
            if time.monotonic() > deadline:
                raise TimeoutError("never reached the follow height")
            await drone.follow_me.set_target_location(target_at(0.0))
            await asyncio.sleep(0.2)
        out["is_active"] = await drone.follow_me.is_active()
        log("following at 8 m; the walk starts")
        started = time.monotonic()
        while (walked_s := (time.monotonic() - started) * time_scale) < walk_s:
            await drone.follow_me.set_target_location(target_at(WALK_M_S * walked_s))
            await asyncio.sleep(0.2)
        end = target_at(WALK_M_S * walk_s)
        await drone.follow_me.set_target_location(
            TargetLocation(end.latitude_deg, end.longitude_deg, end.absolute_altitude_m,
                           0.0, 0.0, 0.0))
        await asyncio.sleep(8.0 / time_scale)   # 8 s of vehicle time to settle
        pos = tel.position
        out["target_end"] = (end.latitude_deg, end.longitude_deg)
        out["vehicle_end"] = (pos.latitude_deg, pos.longitude_deg, pos.relative_altitude_m)
        await drone.follow_me.stop()
        out["is_active_after_stop"] = await drone.follow_me.is_active()
        await drone.action.land()
        await classic_link.wait_until("landed", lambda: tel.in_air is False, timeout)
        out["wall_s"] = time.monotonic() - t0
    log(f"walked {WALK_M_S * walk_s:.1f} m east; the vehicle ended at {out['vehicle_end']}; "
        f"{out['wall_s']:.1f} s wall")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--walk-s", type=float, default=10.0, help="walk time, vehicle s")
    ap.add_argument("--time-scale", type=float, default=1.0,
                    help="vehicle seconds per wall second (sitl up --speed)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per phase")

    async def flight(drone, args):
        await fly(drone, args.walk_s, args.time_scale, args.timeout)

    return classic_link.run_main("follow_me_classic", ap, flight, argv)


if __name__ == "__main__":
    sys.exit(main())
