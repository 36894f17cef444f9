"""MAVSDK against the real autopilot, in both Python APIs: MAVSDK 4.1.0's native binding
(fly_orbit.py, fly_square.py) and the classic asyncio `System()` API of mavsdk-grpc 4.0.5
with its own mavsdk_server binary (fly_orbit_classic.py, fly_square_classic.py); flights,
the scripts' command lines, and parameters.

The flights run at --speed 5, not max: telemetry rates are wall-clock (EXTENDED_SYS_STATE,
the only source of in_air(), comes at 1 Hz), so at ~150x a whole flight can fit between two
samples and MAVSDK would never see the vehicle in the air.
"""

from __future__ import annotations

import asyncio
import math
import os
import socket
import subprocess
import sys

import pytest

import fly_orbit
import fly_orbit_classic
import fly_square
import fly_square_classic
from mambo_gcs import classic_link, mavsdk_link
from mambo_gcs.geo import global_to_ned
from mambo_gcs.paper_flights import ORBIT_CENTRE_NE_M, ORBIT_RADIUS_M

FLIGHT_SPEED = "5"
CENTRE_NORTH_M = ORBIT_CENTRE_NE_M[0]


@pytest.fixture(autouse=True, scope="module")
def _quiet():
    mavsdk_link.quiet_mavsdk_logs()


@pytest.fixture
def mavsdk_on(make_sitl):
    """Factory: (sitl, system) with MAVSDK 4.1 connected to the sitl's API link."""
    opened = []

    def make(speed):
        s = make_sitl(speed)
        connection = mavsdk_link.connect(s.api_url, 15)
        opened.append(connection)
        return s, connection.system

    yield make
    for connection in opened:
        connection.close()


def fly(api: str, sitl, script, mission, timeout: float, log) -> dict:
    """`script.fly(mission)` against `sitl`: in MAVSDK 4.1 (api "v4", `with connect()`) or
    in the classic API (api "classic", `async with classic_link.connect()`)."""
    if api == "v4":
        with mavsdk_link.connect(sitl.api_url, 15) as system:
            return script.fly(system, mission, timeout=timeout, log=log)

    async def classic():
        async with classic_link.connect(sitl.api_url, 15) as drone:
            return await script.fly(drone, mission, timeout=timeout, log=log)
    return asyncio.run(classic())


@pytest.mark.parametrize("api, script", [("v4", fly_square), ("classic", fly_square_classic)])
def test_mavsdk_flies_the_square(api, script, make_sitl):
    lines = []
    out = fly(api, make_sitl(FLIGHT_SPEED), script, script.square_plan(), 90, lines.append)
    assert out["finished"] is True
    assert out["progress"] == (5, 5)
    assert out["seen_in_air"] is True
    assert out["in_air"] is False
    lat, lon, rel_alt = out["final_position"]
    north, east = global_to_ned(lat, lon)
    assert math.hypot(north, east) < 0.3, f"landed {north:.2f} N {east:.2f} E of home"
    assert abs(rel_alt) < 0.2


@pytest.mark.parametrize("api, script", [("v4", fly_orbit), ("classic", fly_orbit_classic)])
def test_mavsdk_flies_the_orbit(api, script, make_sitl):
    lines = []
    out = fly(api, make_sitl(FLIGHT_SPEED), script, script.orbit_items(turns=2), 120,
              lines.append)
    assert out["finished"] is True
    assert out["progress"] == (3, 3)
    assert out["seen_in_air"] is True and out["in_air"] is False
    assert 0.8 < out["max_rel_alt"] < 1.3
    on_orbit = [global_to_ned(lat, lon) for cur, lat, lon, alt in out["track"] if cur == 1]
    print(f"{api} orbit samples (N, E):", [(round(n, 2), round(e, 2)) for n, e in on_orbit])
    assert len(on_orbit) >= 3, f"only {len(on_orbit)} position samples on the orbit"
    radii = [math.hypot(n - CENTRE_NORTH_M, e) for n, e in on_orbit]
    # Samples while the vehicle is still joining the circle are near home, which is on it.
    assert max(abs(r - ORBIT_RADIUS_M) for r in radii) < 0.2, radii
    assert max(n for n, _ in on_orbit) > 0.9, "never got to the far side of the circle"
    # Clockwise seen from above = the bearing from the centre increases (N -> E -> S -> W).
    turned = 0.0
    bearings = [math.atan2(e, n - CENTRE_NORTH_M) for n, e in on_orbit
                if math.hypot(n - CENTRE_NORTH_M, e) > 0.3]
    for a, b in zip(bearings, bearings[1:]):
        turned += (b - a + math.pi) % (2 * math.pi) - math.pi
    assert math.degrees(turned) > 1.5 * 360, f"turned {math.degrees(turned):.0f} deg (+ = cw)"


@pytest.mark.parametrize("script", [fly_orbit, fly_orbit_classic])
def test_fly_orbit_cli(script, make_sitl):
    s = make_sitl(FLIGHT_SPEED)
    done = subprocess.run([sys.executable, script.__file__, "--connect", s.api_url,
                           "--turns", "1", "--timeout", "90"],
                          capture_output=True, text=True, timeout=150)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "mission finished and landed" in done.stdout
    assert "progress 3/3" in done.stdout


def test_fly_square_classic_cli_uses_a_running_mavsdk_server(make_sitl):
    s = make_sitl(FLIGHT_SPEED)

    async def run():
        server = await classic_link.start_server(s.api_url, 15)
        try:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, fly_square_classic.__file__, "--connect", s.api_url,
                "--mavsdk-server", f"127.0.0.1:{server.port}", "--timeout", "90",
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT)
            out, _ = await asyncio.wait_for(proc.communicate(), 150)
            return proc.returncode, out.decode(), server.port
        finally:
            await server.stop()

    rc, out, port = asyncio.run(run())
    assert rc == 0, out
    assert port > 0
    assert "mission finished after" in out and "progress (5, 5)" in out
    assert "on the ground after" in out


def test_both_mavsdk_apis_install_side_by_side_under_their_own_names():
    import mavsdk
    import mavsdk_grpc
    assert os.path.dirname(mavsdk.__file__) != os.path.dirname(mavsdk_grpc.__file__)
    assert mavsdk_grpc.System is classic_link.System
    assert os.access(classic_link.server_binary(), os.X_OK)
    # mavsdk 4's own System is not the classic one: built directly, it says where that went.
    with pytest.raises(TypeError, match="mavsdk_grpc"):
        mavsdk.System()


def _mavsdk_server_children() -> list[int]:
    """Pids of this process's children that run mavsdk_server (Linux /proc)."""
    pids = []
    for d in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{d}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{d}/cmdline", "rb") as fh:
                argv0 = fh.read().split(b"\0")[0]
        except (OSError, ValueError, IndexError):
            continue
        if ppid == os.getpid() and argv0.endswith(b"mavsdk_server"):
            pids.append(int(d))
    return pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_classic_connect_without_an_autopilot_fails_in_time_and_stops_its_server():
    # A UDP port of ours that never answers: mavsdk_server heartbeats into it, nothing comes
    # back, so it never discovers a system and never serves gRPC.
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    silent.settimeout(1.0)
    url = f"udpout://127.0.0.1:{silent.getsockname()[1]}"

    async def run():
        async with classic_link.connect(url, timeout=2.0):
            pytest.fail("connected to nothing")

    try:
        with pytest.raises(classic_link.FlightError, match=f"no autopilot on {url} within 2.0 s"):
            asyncio.run(run())
        assert silent.recv(280), "mavsdk_server sent nothing to the URL"
    finally:
        silent.close()
    assert _mavsdk_server_children() == []


def test_mavsdk_param_get_set_apid_rate_and_takeoff_alt(mavsdk_on):
    from mavsdk.plugins.param import Param
    s, system = mavsdk_on("1")
    p = Param(system)
    before = p.get_param_float("APID_X_BETA_P")
    assert math.isfinite(before) and before != 0.5
    p.set_param_float("APID_X_BETA_P", 0.5)
    assert p.get_param_float("APID_X_BETA_P") == 0.5
    p.set_param_float("MIS_TAKEOFF_ALT", 1.25)
    assert p.get_param_float("MIS_TAKEOFF_ALT") == 1.25
    assert p.get_param_int("CTRL_LAW") in (0, 1, 2)


def test_apid_rate_is_refused_while_armed(mavsdk_on):
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.param import Param, ParamError
    from mavsdk.plugins.telemetry import Telemetry
    s, system = mavsdk_on("1")
    p, action, tel = Param(system), Action(system), Telemetry(system)
    before = p.get_param_float("APID_X_BETA_P")
    # Right after connecting the estimate may not be valid yet (arming is then refused,
    # TEMPORARILY_REJECTED): wait for the position estimate, as the flights do.
    mavsdk_link.wait_for("a position estimate",
                         lambda: math.isfinite(tel.position().latitude_deg), 30)

    def armed() -> bool:
        try:
            action.arm()
        except Exception:  # ActionError while the estimator is not ready: try again
            return False
        return True

    mavsdk_link.wait_for("arming accepted", armed, 30, period=0.5)
    mavsdk_link.wait_for("armed()", tel.armed, 5)
    with pytest.raises(ParamError):
        p.set_param_float("APID_X_BETA_P", before + 0.25)
    action.disarm()
    assert p.get_param_float("APID_X_BETA_P") == before
