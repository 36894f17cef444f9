"""MAVSDK 4.1.0 (native binding) against the real autopilot: flights and parameters.

The flights run at --speed 5, not max: telemetry rates are wall-clock (EXTENDED_SYS_STATE,
the only source of in_air(), comes at 1 Hz), so at ~150x a whole flight can fit between two
samples and MAVSDK would never see the vehicle in the air.
"""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

import fly_orbit
import fly_square
from mambo_gcs import mavsdk_link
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


def fly(sitl, script, mission, timeout: float, log) -> dict:
    """`script.fly(mission)` against `sitl` with MAVSDK 4.1 (`with connect()`)."""
    with mavsdk_link.connect(sitl.api_url, 15) as system:
        return script.fly(system, mission, timeout=timeout, log=log)


def test_mavsdk_flies_the_square(make_sitl):
    lines = []
    out = fly(make_sitl(FLIGHT_SPEED), fly_square, fly_square.square_plan(), 90, lines.append)
    assert out["finished"] is True
    assert out["progress"] == (5, 5)
    assert out["seen_in_air"] is True
    assert out["in_air"] is False
    lat, lon, rel_alt = out["final_position"]
    north, east = global_to_ned(lat, lon)
    assert math.hypot(north, east) < 0.3, f"landed {north:.2f} N {east:.2f} E of home"
    assert abs(rel_alt) < 0.2


def test_mavsdk_flies_the_orbit(make_sitl):
    lines = []
    out = fly(make_sitl(FLIGHT_SPEED), fly_orbit, fly_orbit.orbit_items(turns=2), 120,
              lines.append)
    assert out["finished"] is True
    assert out["progress"] == (3, 3)
    assert out["seen_in_air"] is True and out["in_air"] is False
    assert 0.8 < out["max_rel_alt"] < 1.3
    on_orbit = [global_to_ned(lat, lon) for cur, lat, lon, alt in out["track"] if cur == 1]
    print("orbit samples (N, E):", [(round(n, 2), round(e, 2)) for n, e in on_orbit])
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


def test_fly_orbit_cli(make_sitl):
    s = make_sitl(FLIGHT_SPEED)
    done = subprocess.run([sys.executable, fly_orbit.__file__, "--connect", s.api_url,
                           "--turns", "1", "--timeout", "90"],
                          capture_output=True, text=True, timeout=150)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "mission finished and landed" in done.stdout
    assert "progress 3/3" in done.stdout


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
    action.arm()
    mavsdk_link.wait_for("armed()", tel.armed, 5)
    with pytest.raises(ParamError):
        p.set_param_float("APID_X_BETA_P", before + 0.25)
    action.disarm()
    assert p.get_param_float("APID_X_BETA_P") == before
