#!/usr/bin/env python3
"""Read the sensor streams with the classic asyncio MAVSDK-Python API (`System()`):
telemetry.gps_info() once, then telemetry.set_rate_imu(HZ) and HZ-rate telemetry.imu()
samples; print a JSON summary.

Usage:
    python gcs-scripts/telemetry_streams_classic.py [--connect udpin://127.0.0.1:14540]
                                                    [--imu-hz 50] [--samples 100]
                                                    [--timeout 30] [--mavsdk-server HOST:PORT]

What reaches MAVSDK: gps_info() is the autopilot's GPS_RAW_INT (satellites_visible,
fix_type: the simulated receiver's fix, NO_GPS without one); set_rate_imu(HZ) sends
SET_MESSAGE_INTERVAL(105, 1e6/HZ µs) and imu() is its HIGHRES_IMU (FRD specific force
m/s², rates rad/s, field gauss, the barometer's temperature; the timestamp is the vehicle's
simulated clock, µs). The first --skip samples after the rate change are dropped, then
--samples are kept.

The JSON: {"gps": {"num_satellites", "fix_type"}, "imu": {"rate_hz_set", "samples",
"rate_hz_wall", "rate_hz_vehicle", "accel_frd_mean_m_s2", "gyro_frd_mean_rad_s",
"mag_frd_mean_gauss", "temperature_degc"}}: rate_hz_wall counts the samples over the
wall-clock span of their arrival, rate_hz_vehicle over the span of their timestamps
(streams are paced in wall time, so the two agree at `sitl up --speed 1` only); the means
are over the samples kept.

Functions (read) are importable; read is a coroutine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from mambo_gcs import classic_link

DEFAULT_IMU_HZ = 50.0
DEFAULT_SAMPLES = 100
DEFAULT_SKIP = 5


def _mean(rows: list[tuple[float, float, float]]) -> list[float]:
    return [sum(r[i] for r in rows) / len(rows) for i in range(3)]


def _rate(times: list[float]) -> float:
    span = times[-1] - times[0]
    return (len(times) - 1) / span if span > 0 else float("nan")


async def _first(stream, what: str, timeout: float):
    async def take():
        async for value in stream:
            return value
        raise classic_link.FlightError(f"{what} ended without a value")
    return await classic_link.bounded(what, take(), timeout)


async def read(drone, imu_hz: float = DEFAULT_IMU_HZ, samples: int = DEFAULT_SAMPLES,
               timeout: float = 30.0, skip: int = DEFAULT_SKIP) -> dict:
    """One gps_info(), then set_rate_imu(imu_hz) and `samples` imu() samples (after
    dropping `skip`); the summary (see the module documentation)."""
    gps = await _first(drone.telemetry.gps_info(), "telemetry.gps_info()", timeout)
    await drone.telemetry.set_rate_imu(imu_hz)
    kept: list = []
    wall: list[float] = []

    async def collect():
        seen = 0
        async for imu in drone.telemetry.imu():
            seen += 1
            if seen <= skip:
                continue
            kept.append(imu)
            wall.append(time.monotonic())
            if len(kept) >= samples:
                return

    await classic_link.bounded(f"{samples} telemetry.imu() samples", collect(), timeout)
    accel = [(i.acceleration_frd.forward_m_s2, i.acceleration_frd.right_m_s2,
              i.acceleration_frd.down_m_s2) for i in kept]
    gyro = [(i.angular_velocity_frd.forward_rad_s, i.angular_velocity_frd.right_rad_s,
             i.angular_velocity_frd.down_rad_s) for i in kept]
    mag = [(i.magnetic_field_frd.forward_gauss, i.magnetic_field_frd.right_gauss,
            i.magnetic_field_frd.down_gauss) for i in kept]
    return {
        "gps": {"num_satellites": gps.num_satellites, "fix_type": gps.fix_type.name},
        "imu": {
            "rate_hz_set": imu_hz,
            "samples": len(kept),
            "rate_hz_wall": _rate(wall),
            "rate_hz_vehicle": _rate([i.timestamp_us * 1e-6 for i in kept]),
            "accel_frd_mean_m_s2": _mean(accel),
            "gyro_frd_mean_rad_s": _mean(gyro),
            "mag_frd_mean_gauss": _mean(mag),
            "temperature_degc": kept[-1].temperature_degc,
        },
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--imu-hz", type=float, default=DEFAULT_IMU_HZ,
                    help="telemetry.set_rate_imu rate, Hz (default %(default)s)")
    ap.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                    help="imu() samples to keep (default %(default)s)")
    ap.add_argument("--skip", type=int, default=DEFAULT_SKIP,
                    help="imu() samples dropped after the rate change (default %(default)s)")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds for the readings")

    async def readings(drone, args):
        out = await read(drone, args.imu_hz, args.samples, args.timeout, args.skip)
        print(json.dumps(out, indent=2))

    return classic_link.run_main("telemetry_streams_classic", ap, readings, argv)


if __name__ == "__main__":
    sys.exit(main())
