"""The sensor streams through the classic asyncio MAVSDK-Python API (`System()`), against
one `sitl up --speed 1` on the ground, no flight: telemetry_streams_classic.read gives
gps_info() from GPS_RAW_INT and, after set_rate_imu(50) (SET_MESSAGE_INTERVAL 105 on the
API link), imu() from HIGHRES_IMU.

At --speed 1 the vehicle's clock runs with the wall clock, so the 50 Hz (wall-time) stream
is also 50 Hz on the HIGHRES_IMU timestamps (the simulated clock). A loaded machine can
deliver the lockstep a little slower than real time, or the samples in bursts: the rates
are judged within 20 %. Budget: well under 30 s (about 4 s of it is the reading).
"""

from __future__ import annotations

import asyncio
import os
import tomllib

import pytest

import telemetry_streams_classic
from conftest import ROOT
from mambo_gcs import classic_link, mavsdk_link

IMU_HZ = 50.0
SAMPLES = 100
G_M_S2 = 9.81


def world_gps() -> dict:
    """The simulated receiver's settings ([sensors.gps] of config/world/mambo.toml)."""
    with open(os.path.join(ROOT, "config", "world", "mambo.toml"), "rb") as fh:
        return tomllib.load(fh)["sensors"]["gps"]


@pytest.fixture(autouse=True, scope="module")
def _quiet():
    mavsdk_link.quiet_mavsdk_logs()


# A wall-clock rate: measured alone, after the tests that run two at a time.
@pytest.mark.serial
def test_classic_mavsdk_reads_the_simulated_gps_and_a_50_hz_imu_while_landed(make_sitl):
    s = make_sitl("1")

    async def run() -> dict:
        async with classic_link.connect(s.api_url, 15) as drone:
            return await telemetry_streams_classic.read(drone, IMU_HZ, SAMPLES, timeout=20)

    out = asyncio.run(run())
    print(out)
    gps, imu = out["gps"], out["imu"]
    # What the simulator's receiver says: a 3-D fix of its satellites.
    world = world_gps()
    assert world["enabled"] and world["fix_type"] == 3
    assert gps["fix_type"] == "FIX_3D"
    assert gps["num_satellites"] == world["satellites"]
    # Landed and level: the accelerometer reads −g along body z (noise and turn-on bias of
    # a few hundredths), no rotation.
    fwd, right, down = imu["accel_frd_mean_m_s2"]
    assert abs(down + G_M_S2) < 0.2, imu
    assert abs(fwd) < 0.2 and abs(right) < 0.2, imu
    assert all(abs(w) < 0.05 for w in imu["gyro_frd_mean_rad_s"]), imu
    # The Earth's field of the world (0.21 N, 0.43 down gauss, heading about north).
    assert abs(imu["mag_frd_mean_gauss"][2] - 0.43) < 0.05, imu
    assert imu["samples"] == SAMPLES
    assert 0.8 * IMU_HZ <= imu["rate_hz_wall"] <= 1.2 * IMU_HZ, imu
    assert 0.8 * IMU_HZ <= imu["rate_hz_vehicle"] <= 1.2 * IMU_HZ, imu
