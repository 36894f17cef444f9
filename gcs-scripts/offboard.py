#!/usr/bin/env python3
"""Offboard with MAVSDK 4.1.0's native binding: the flows of MAVSDK-Python's
offboard_position_ned and offboard_velocity_ned examples, flown on the Mambo.

Usage:
    python gcs-scripts/offboard.py [--connect udpin://127.0.0.1:14540] [--alt 5.0]
                                   [--side 5.0] [--timeout 300]

The same flight as offboard_classic.py (the classic asyncio API): arm, an initial
setpoint, Offboard.start() (MAVSDK streams the last setpoint at 20 Hz), up to --alt, the
corners of a --side square (a setpoint each 10 s), 1 m/s east for 4 s, Offboard.stop(),
Action.land(). Returns the position error at the end of each hold (the vehicle's estimate,
telemetry position_velocity_ned) and the mean of its velocity estimate on the leg.

Functions (fly) are importable; the classic-API twin is offboard_classic.py.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Offboard, PositionNedYaw, VelocityNedYaw
from mavsdk.plugins.telemetry import Telemetry

from mambo_gcs import mavsdk_link


def fly(system, alt: float = 5.0, side: float = 5.0, hold_s: float = 10.0,
        timeout: float = 300.0, log=print) -> dict:
    """Arm, Offboard position square and velocity leg, stop, land. Returns `corners`
    [(setpoint n, e, d), error m], `velocity_leg` mean (n, e) m/s and `landed`."""
    action, offboard, telemetry = Action(system), Offboard(system), Telemetry(system)
    out: dict = {"corners": [], "seen_in_air": False}
    mavsdk_link.wait_for("a position estimate", lambda: math.isfinite(
        telemetry.position().latitude_deg), 30)

    def ned() -> tuple[float, float, float]:
        p = telemetry.position_velocity_ned().position
        return p.north_m, p.east_m, p.down_m

    def in_air() -> bool:
        flying = telemetry.in_air()
        out["seen_in_air"] |= flying
        return flying

    action.arm()
    log("armed")
    offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
    offboard.start()
    log("offboard started")
    for n, e in [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]:
        sp = (n, e, -alt)
        offboard.set_position_ned(PositionNedYaw(n, e, -alt, 0.0))
        log(f"setpoint {sp}")
        t_end = time.monotonic() + hold_s
        while time.monotonic() < t_end:
            in_air()
            time.sleep(0.5)
        err = math.dist(ned(), sp)
        out["corners"].append((sp, err))
        log(f"  error at the end of the hold: {err:.3f} m")
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 1.0, 0.0, 0.0))
    time.sleep(1.0)
    samples = []
    for _ in range(6):
        time.sleep(0.5)
        v = telemetry.position_velocity_ned().velocity
        samples.append((v.north_m_s, v.east_m_s))
    out["velocity_leg"] = tuple(sum(c) / len(samples) for c in zip(*samples))
    log(f"velocity leg: mean {out['velocity_leg']} m/s")
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    time.sleep(1.0)
    offboard.stop()
    log("offboard stopped")
    action.land()
    mavsdk_link.wait_for("in_air() true, then false",
                         lambda: not in_air() and out["seen_in_air"], timeout)
    out["landed"] = True
    log("landed")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default=mavsdk_link.DEFAULT_URL,
                    help="autopilot URL (default %(default)s)")
    ap.add_argument("--alt", type=float, default=5.0, help="height of the square, m")
    ap.add_argument("--side", type=float, default=5.0, help="side of the square, m")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall seconds per wait")
    args = ap.parse_args(argv)
    mavsdk_link.quiet_mavsdk_logs()
    try:
        with mavsdk_link.connect(args.connect, 15) as system:
            fly(system, args.alt, args.side, timeout=args.timeout)
    except Exception as e:  # noqa: BLE001 - the command line reports any failure
        print(f"offboard: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
