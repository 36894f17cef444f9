"""Fifty vehicles from ONE `sitl up --vehicles 50 --speed 1`, all seen by ONE MAVSDK 4.1.0
instance on the ground-station port, which then flies a mission on vehicle 42.

Every vehicle's GCS link sends to the same ground-station address (as PX4's do to 14550;
here the test's own port, conftest.gcs_port), each with its own system id 1 + i. One
`Mavsdk` (one embedded mavsdk_server) listening there (`udpin://`) discovers them all from
their heartbeats: `get_systems()` lists one System per system id, and the plugins take any
of them, so one instance drives any vehicle, not only the first (docs/sitl.md, Many
vehicles). Vehicle 42 (instance base + 42, past PX4's 40-instance API layout) flies the
orbit mission (upload, arm, start, finished, landed and disarmed) while the other 49 idle;
then every one of the 50 is still connected and none of the pairs stopped.

--speed 1: this is the paced case whose idle cost issue 19 cut (one core would not hold 50
vehicles at 1x before). Every wait is bounded in wall time. Marked `serial`: 100
processes at 1x need most of the machine, so it runs alone (tests/run-all.sh).
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

import fly_orbit
from conftest import Sitl
from mambo_gcs import mavsdk_link

VEHICLES = 50
FLOWN = 42
# Every vehicle's first heartbeat, after the 100 processes have started (bounded).
DISCOVERY_CAP_S = 40.0
FLIGHT_WALL_CAP_S = 60.0

pytestmark = pytest.mark.serial


_bounded = mavsdk_link.bounded


def _until(what: str, predicate, timeout: float):
    """Poll at 10 Hz: one MAVSDK serves all the vehicles' traffic here."""
    return mavsdk_link.until(what, predicate, timeout, period=0.1)


async def see_all_and_fly_one(gcs_port: int, base: int) -> dict:
    """One Mavsdk on the ground-station port: every system's id, then vehicle FLOWN's flight."""
    url = f"udpin://127.0.0.1:{gcs_port}"
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    tasks = []
    out = {}
    try:
        await mavsdk.add_any_connection(url)
        t0 = time.monotonic()

        async def all_seen():
            return await mavsdk.system_count() >= VEHICLES

        await _until(f"{VEHICLES} systems on {url}", all_seen, DISCOVERY_CAP_S)
        out["discovery_s"] = time.monotonic() - t0
        systems = await mavsdk.get_systems()
        by_id = {await s.get_system_id(): s for s in systems}
        out["system_ids"] = sorted(by_id)
        system = by_id[base + FLOWN + 1]
        action, mission, tel = ActionAsync(system), MissionRawAsync(system), TelemetryAsync(system)
        await _bounded("the mission upload", mission.upload_mission(fly_orbit.orbit_items(turns=1)),
                       15.0)

        tasks = mavsdk_link.watch_in_air_and_armed(tel, out)

        async def has_position():
            return math.isfinite((await tel.position()).latitude_deg)

        await _until("a position estimate", has_position, 20.0)
        await mavsdk_link.fly_uploaded_mission(action, mission, out, FLIGHT_WALL_CAP_S, 0.1)
        # Still all there after the flight: each system is connected (heard within MAVSDK's
        # timeout).
        out["connected"] = [sid for sid, s in by_id.items() if await s.is_connected()]
        return out
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        mavsdk.destroy()


@pytest.fixture(autouse=True, scope="module")
def _quiet():
    mavsdk_link.quiet_mavsdk_logs()


def test_one_mavsdk_on_the_gcs_port_sees_fifty_vehicles_and_flies_vehicle_42(tmp_path):
    t_start = time.monotonic()
    s = Sitl(tmp_path, "1", vehicles=VEHICLES)
    try:
        r = asyncio.run(asyncio.wait_for(see_all_and_fly_one(s.gcs_port, s.instance),
                                         DISCOVERY_CAP_S + FLIGHT_WALL_CAP_S + 60.0))
        alive = s.proc.poll() is None
    except Exception as e:
        pytest.fail(f"{type(e).__name__}: {e}\n{' '.join(s.cmd)}\n{s.log()}")
    finally:
        rc = s.stop()
    wall = time.monotonic() - t_start
    log = s.log()
    assert alive, f"sitl up ended during the test:\n{log}"
    assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{log}"
    assert "ended:" not in log, f"a pair stopped by itself:\n{log}"
    ids = list(range(s.instance + 1, s.instance + 1 + VEHICLES))
    assert r["system_ids"] == ids, r["system_ids"]
    assert sorted(r["connected"]) == ids, f"not connected: {set(ids) - set(r['connected'])}"
    assert r["finished"] is True and r["seen_in_air"], r
    assert r["in_air"] is False and r["armed"] is False, r
    # Vehicle 42 is past PX4's API layout: its line names the API ports 16500+i -> 15500+i.
    i = s.instance + FLOWN
    assert f"vehicle {FLOWN}: system {i + 1}," in log
    assert f"API link udp:127.0.0.1:{16500 + i} -> 127.0.0.1:{15500 + i}" in log, log
    # Printed, not asserted: wall time measures the machine's load (docs/performance.md).
    print(f"{VEHICLES} vehicles at --speed 1: all {VEHICLES} seen in {r['discovery_s']:.1f} s, "
          f"vehicle {FLOWN}'s orbit flown in {r['flight_wall_s']:.1f} s, {wall:.1f} s wall in all")
