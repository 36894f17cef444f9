"""Three vehicles from ONE `sitl up --vehicles 3`, flown at the same time by three MAVSDK 4.1.0
clients (one Mavsdk/System per vehicle, each on its own API port, conftest.api_ports).

Each vehicle flies its own orbit: radius 0.5 m at 1 m, about a centre 0.5 m from home in its
own direction (0, 120 and 240 degrees from north), so every circle passes through home, where
the vehicle takes off and lands, and the centres are 0.87 m apart. Vehicle 1 turns
anticlockwise, the others clockwise. The three flights run concurrently (asyncio.gather over
MAVSDK's asyncio wrapper); every wait is bounded in wall time. A second test kills one
vehicle's simulator and checks that `sitl up` names it and stops the other pair.

--speed 5, as test_mavsdk.py: telemetry rates are wall-clock, and in_air() comes at 1 Hz.
"""

from __future__ import annotations

import asyncio
import math
import os
import re
import signal
import sys
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

import fly_orbit
from conftest import Sitl, api_ports
from mambo_gcs import mavsdk_link
from mambo_gcs.geo import global_to_ned

VEHICLES = 3
SPEED = "5"
RADIUS_M = 0.5
TURNS = 2
CENTRE_OFFSET_M = 0.5
# Bound on the RMS of (distance to the vehicle's own centre - radius) while on the orbit,
# from MAVSDK's position (the autopilot's estimate); `sitl fly orbit` measures 22-50 mm
# from the simulator's truth.
RMS_BOUND_M = 0.1
FLIGHT_WALL_CAP_S = 60.0


def centre(j: int) -> tuple[float, float]:
    """Vehicle j's orbit centre (north, east), 0.5 m from home at 120 j degrees."""
    a = math.radians(120.0 * j)
    return CENTRE_OFFSET_M * math.cos(a), CENTRE_OFFSET_M * math.sin(a)


def radius_rms(track, c) -> float:
    """RMS of (distance to c - RADIUS_M) over (north, east) samples."""
    return math.sqrt(sum((math.hypot(n - c[0], e - c[1]) - RADIUS_M) ** 2 for n, e in track)
                     / len(track))


_bounded = mavsdk_link.bounded
_until = mavsdk_link.until


async def fly_vehicle(j: int, instance: int) -> dict:
    """Connect to vehicle j's API link, fly its orbit, return what was measured."""
    url = f"udpin://127.0.0.1:{api_ports(instance)[1]}"
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    tasks = []
    try:
        await mavsdk.add_any_connection(url)
        system = await _bounded(f"an autopilot on {url}", mavsdk.first_autopilot(15.0), 20.0)
        assert system is not None, f"no autopilot on {url}"
        out = {"system_id": await system.get_system_id(), "track": [], "seen_in_air": False,
               "in_air": None, "armed": None, "current": 0}
        action, mission, tel = ActionAsync(system), MissionRawAsync(system), TelemetryAsync(system)
        clockwise = j != 1
        items = fly_orbit.orbit_items(turns=TURNS, radius=RADIUS_M if clockwise else -RADIUS_M,
                                      centre=centre(j))
        await _bounded("the mission upload", mission.upload_mission(items), 15.0)

        async def positions():
            async for p in tel.subscribe_position():
                if math.isfinite(p.latitude_deg):
                    out["track"].append((out["current"], p.latitude_deg, p.longitude_deg,
                                         p.relative_altitude_m))

        async def progress():
            async for p in mission.subscribe_mission_progress():
                out["current"] = p.current

        tasks = [asyncio.create_task(c()) for c in (positions, progress)]
        tasks += mavsdk_link.watch_in_air_and_armed(tel, out)
        await _until("a position estimate", lambda: _has(out["track"]), 20.0)
        await mavsdk_link.fly_uploaded_mission(action, mission, out, FLIGHT_WALL_CAP_S)
        out["final"] = await tel.position()
        return out
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        mavsdk.destroy()


async def _has(xs) -> bool:
    return len(xs) > 0


async def fly_all(base: int):
    return await asyncio.gather(*(fly_vehicle(j, base + j) for j in range(VEHICLES)))


@pytest.fixture(autouse=True, scope="module")
def _quiet():
    mavsdk_link.quiet_mavsdk_logs()


def test_three_vehicles_of_one_sitl_up_fly_their_own_orbits_at_once(tmp_path):
    t_start = time.monotonic()
    s = Sitl(tmp_path, SPEED, vehicles=VEHICLES)
    try:
        results = asyncio.run(asyncio.wait_for(fly_all(s.instance), FLIGHT_WALL_CAP_S + 40.0))
    except Exception as e:
        pytest.fail(f"{type(e).__name__}: {e}\n{' '.join(s.cmd)}\n{s.log()}")
    finally:
        rc = s.stop()
    wall = time.monotonic() - t_start
    log = s.log()
    assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{log}"
    for j in range(VEHICLES):
        assert f"vehicle {j}: system {s.instance + j + 1}," in log, log

    centres = [centre(j) for j in range(VEHICLES)]
    for j, r in enumerate(results):
        assert r["system_id"] == s.instance + 1 + j
        assert r["finished"] is True, f"vehicle {j}: mission not finished"
        assert r["seen_in_air"] and r["in_air"] is False and r["armed"] is False, r
        assert 0.8 < max(alt for *_, alt in r["track"]) < 1.3
        n, e = global_to_ned(r["final"].latitude_deg, r["final"].longitude_deg)
        assert math.hypot(n, e) < 0.3, f"vehicle {j} landed {n:.2f} N {e:.2f} E of home"
        on_orbit = [global_to_ned(lat, lon) for cur, lat, lon, _ in r["track"] if cur == 1]
        assert len(on_orbit) >= 50, f"vehicle {j}: {len(on_orbit)} samples on the orbit"
        own = radius_rms(on_orbit, centres[j])
        others = [radius_rms(on_orbit, c) for k, c in enumerate(centres) if k != j]
        mean_n = sum(p[0] for p in on_orbit) / len(on_orbit)
        mean_e = sum(p[1] for p in on_orbit) / len(on_orbit)
        off = math.hypot(mean_n - centres[j][0], mean_e - centres[j][1])
        print(f"vehicle {j} (system {r['system_id']}): {len(on_orbit)} samples on the orbit, "
              f"radius error RMS {own * 1e3:.1f} mm about its centre, "
              f"{min(others) * 1e3:.0f} mm about the nearest other one; track mean "
              f"{off * 1e3:.0f} mm from its centre; flight {r['flight_wall_s']:.1f} s wall")
        assert own < RMS_BOUND_M, f"vehicle {j}: radius error RMS {own:.3f} m"
        assert min(others) > 0.25, f"vehicle {j} also fits another's circle: {others}"
        assert off < 0.15, f"vehicle {j}'s track is centred {off:.2f} m from its centre"
        # Direction: the bearing from the centre turns +(cw) or -(anticlockwise) by > 1.5 turns.
        c = centres[j]
        bearings = [math.atan2(e - c[1], n - c[0]) for n, e in on_orbit]
        turned = sum((b - a + math.pi) % (2 * math.pi) - math.pi
                     for a, b in zip(bearings, bearings[1:]))
        sign = -1.0 if j == 1 else 1.0
        assert sign * math.degrees(turned) > 1.5 * 360, f"vehicle {j} turned {turned:.1f} rad"
    # Printed, not asserted: wall time measures the machine's load, not the vehicles (each
    # wait above is bounded, so a hang still fails); docs/performance.md reports it.
    print(f"3 vehicles, one sitl up at --speed {SPEED}: {wall:.1f} s wall in all")


def _children(pid: int) -> dict[int, list[str]]:
    """{pid: argv} of the processes whose parent is `pid` (Linux /proc)."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                with open(f"/proc/{d}/cmdline", "rb") as fh:
                    out[int(d)] = [a.decode() for a in fh.read().split(b"\0") if a]
        except (OSError, ValueError, IndexError):
            continue
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_when_one_vehicles_simulator_dies_sitl_up_names_it_and_stops_the_others(tmp_path):
    s = Sitl(tmp_path, "1", vehicles=2)
    try:
        deadline = time.monotonic() + 10.0
        kids = {}
        while len(kids) < 4 and time.monotonic() < deadline:
            kids = _children(s.proc.pid)
            time.sleep(0.05)
        assert len(kids) == 4, f"expected 2 simulators and 2 autopilots, saw {kids}"
        victim = [p for p, argv in kids.items()
                  if "serve" in argv and argv[argv.index("--instance") + 1] == str(s.instance + 1)]
        assert len(victim) == 1, kids
        time.sleep(1.0)  # both pairs stepping
        os.kill(victim[0], signal.SIGKILL)
        rc = s.proc.wait(15.0)
    finally:
        s.stop()
    log = s.log()
    assert rc == 1, f"sitl up exited {rc}:\n{log}"
    assert f"vehicle 1 (system {s.instance + 2}) ended" in log, log
    assert "stopping all" in log
    assert f"vehicle 0 (system {s.instance + 1}) stopped" in log, log
    for pid in kids:
        assert not os.path.exists(f"/proc/{pid}") or _zombie_or_gone(pid), f"{pid} outlived sitl up"


def _zombie_or_gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def test_duration_reached_by_one_vehicle_ends_all_and_exits_0(tmp_path):
    s = Sitl(tmp_path, "max", extra_args=("--duration", "2"), vehicles=2)
    try:
        rc = s.proc.wait(30.0)
    finally:
        s.stop()
    log = s.log()
    assert rc == 0, f"sitl up exited {rc}:\n{log}"
    assert re.search(r"vehicle [01] \(system \d+\) ended: autopilot exit status: 0", log), log
    for j in range(2):
        assert f"vehicle {j} (system {s.instance + 1 + j}) stopped" in log, log
