#!/usr/bin/env python3
"""Calibrate the sensors with the classic asyncio MAVSDK-Python API (`System()`), as
MAVSDK-Python's calibration example does: gyroscope, accelerometer, magnetometer and level
horizon, one after the other, each followed with `async for progress_data in
drone.calibration.calibrate_*()` until it completes.

Usage:
    python gcs-scripts/calibration_classic.py [--connect udpin://127.0.0.1:14540]
                                              [--timeout 30] [--mavsdk-server HOST:PORT]

Against `sitl up` the calibrations are simulated (docs/mavlink.md, PREFLIGHT_CALIBRATION):
the autopilot answers MAV_CMD_PREFLIGHT_CALIBRATION with PX4's `[cal]` STATUSTEXTs, which
MAVSDK's Calibration plugin turns into progress and instructions; the accelerometer's and
magnetometer's six sides are "detected" in turn, a few seconds in all.

It prints a JSON summary, one entry per calibration: whether it completed, the progress
values seen (0..1), the instructions (status texts) and the wall-clock seconds it took.
Exit status 0 when all four completed, 1 otherwise.

Functions (calibrate, calibrate_all) are importable; both are coroutines.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time

from mambo_gcs import classic_link

# MAVSDK-Python's calibration example order, with the plugin call of each.
CALIBRATIONS = (
    ("gyro", "calibrate_gyro"),
    ("accelerometer", "calibrate_accelerometer"),
    ("magnetometer", "calibrate_magnetometer"),
    ("level_horizon", "calibrate_level_horizon"),
)


async def calibrate(drone, name: str, timeout: float, log=print) -> dict:
    """Run one calibration (`name` from CALIBRATIONS) to its end; what it reported. A
    CalibrationError (denied, failed, cancelled ...) is recorded as `error`, not raised."""
    method = dict(CALIBRATIONS)[name]
    out: dict = {"completed": False, "progress": [], "instructions": [], "error": None}
    t0 = time.monotonic()

    async def follow() -> None:
        async for p in getattr(drone.calibration, method)():
            if p.has_progress:
                out["progress"].append(round(p.progress, 3))
            if p.has_status_text:
                out["instructions"].append(p.status_text)
        out["completed"] = True

    log(f"-- Starting {name.replace('_', ' ')} calibration")
    try:
        await asyncio.wait_for(follow(), timeout)
    except asyncio.TimeoutError:
        out["error"] = f"not finished after {timeout} s"
    except Exception as e:  # CalibrationError from the plugin
        out["error"] = f"{type(e).__name__}: {e}"
    out["seconds"] = round(time.monotonic() - t0, 2)
    out["max_progress"] = max(out["progress"], default=None)
    log(f"-- {name} calibration {'finished' if out['completed'] else 'failed: ' + out['error']}"
        f" in {out['seconds']} s (progress up to {out['max_progress']})")
    return out


async def calibrate_all(drone, timeout: float = 30.0, log=print) -> dict:
    """The four calibrations in the example's order; each entry as `calibrate` returns it."""
    return {name: await calibrate(drone, name, timeout, log) for name, _ in CALIBRATIONS}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--timeout", type=float, default=30.0,
                    help="wall seconds for each calibration (default %(default)s)")
    summary: dict = {}

    async def run(drone, args):
        summary.update(await calibrate_all(drone, args.timeout,
                                           log=lambda s: print(s, file=sys.stderr)))

    rc = classic_link.run_main("calibration_classic", ap, run, argv)
    print(json.dumps(summary, indent=2))
    if rc == 0 and not all(c["completed"] for c in summary.values()):
        rc = 1
    return rc


if __name__ == "__main__":
    sys.exit(main())
