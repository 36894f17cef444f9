#!/usr/bin/env python3
"""Offboard with the classic asyncio MAVSDK-Python API (`System()`): the flows of
MAVSDK-Python's offboard_position_ned and offboard_velocity_ned examples, flown on the Mambo.

Usage:
    python gcs-scripts/offboard_classic.py [--connect udpin://127.0.0.1:14540]
                                           [--alt 5.0] [--side 5.0] [--timeout 300]
                                           [--mavsdk-server HOST:PORT]

As the examples: arm, send an initial setpoint, offboard.start() (DO_SET_MODE 6 after the
setpoint stream has run; MAVSDK streams the last setpoint at 20 Hz), then
  * position NED: up to --alt, then the corners of a --side square, a setpoint each 10 s;
  * velocity NED: 1 m/s east for 4 s, then 0;
then offboard.stop() (back to Hold) and action.land(). While each setpoint is held the
script reads the vehicle's position (telemetry position_velocity_ned) and returns the error
at the end of each hold, and the mean of its velocity estimate (position_velocity_ned) over
the velocity leg.

Functions (fly) are importable; fly is a coroutine.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import time

from mavsdk_grpc.offboard import PositionNedYaw, VelocityNedYaw

from mambo_gcs import classic_link
from mambo_gcs.geo import global_to_ned


def ned(tel) -> tuple[float, float, float]:
    """The vehicle's position estimate as north, east, down about home, m."""
    p = tel.position
    n, e = global_to_ned(p.latitude_deg, p.longitude_deg)
    return n, e, -p.relative_altitude_m


async def _velocity_ned(drone):
    """The next velocity estimate (NED, m/s) of telemetry position_velocity_ned."""
    async for pv in drone.telemetry.position_velocity_ned():
        return pv.velocity


async def _hold(tel, seconds: float, log) -> None:
    """Wait `seconds` of wall time while MAVSDK streams the setpoint."""
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        await asyncio.sleep(0.5)
        n, e, d = ned(tel)
        log(f"  at n {n:6.2f}  e {e:6.2f}  d {d:6.2f}  "
            f"mode {getattr(tel.flight_mode, 'name', '?')}")


async def fly(drone, alt: float = 5.0, side: float = 5.0, hold_s: float = 10.0,
              timeout: float = 300.0, log=print) -> dict:
    """Arm, Offboard position square and velocity leg, stop, land. Returns what was seen:
    `corners` [(setpoint n, e, d), error m], `velocity_leg` mean (n, e) m/s, `landed`."""
    out: dict = {"corners": []}
    async with classic_link.watching(drone) as tel:
        await classic_link.wait_until("a position estimate", tel.has_position, 30)
        await drone.action.arm()
        log("armed")
        await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()
        log("offboard started")
        corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
        for n, e in corners:
            sp = (n, e, -alt)
            await drone.offboard.set_position_ned(PositionNedYaw(n, e, -alt, 0.0))
            log(f"setpoint {sp}")
            await _hold(tel, hold_s, log)
            err = math.dist(ned(tel), sp)
            out["corners"].append((sp, err))
            log(f"  error at the end of the hold: {err:.3f} m")
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 1.0, 0.0, 0.0))
        await asyncio.sleep(1.0)
        # The vehicle's own velocity estimate (independent of the simulator's pacing).
        samples = []
        for _ in range(6):
            await asyncio.sleep(0.5)
            v = await _velocity_ned(drone)
            samples.append((v.north_m_s, v.east_m_s))
        out["velocity_leg"] = tuple(sum(c) / len(samples) for c in zip(*samples))
        log(f"velocity leg: mean {out['velocity_leg']} m/s")
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(1.0)
        await drone.offboard.stop()
        log("offboard stopped")
        await drone.action.land()
        await classic_link.wait_until("in_air() true, then false",
                                      lambda: tel.seen_in_air and tel.in_air is False, timeout)
        out["landed"] = True
        log("landed")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--alt", type=float, default=5.0, help="height of the square, m")
    ap.add_argument("--side", type=float, default=5.0, help="side of the square, m")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall seconds per wait")
    return classic_link.run_main(
        "offboard_classic", ap,
        lambda drone, args: fly(drone, args.alt, args.side, timeout=args.timeout), argv)


if __name__ == "__main__":
    raise SystemExit(main())
