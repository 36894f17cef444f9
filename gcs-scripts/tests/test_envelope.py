"""The flight envelope end to end (docs/mavlink.md, "Commands" and "The flight envelope"):
ground-station commands sent the way pymavlink and MAVSDK 4.1.0 users send them, judged on
the simulator's truth (`sitl up --sim-log FILE`: NED about home, z down, one row per 5 ms step).

  * NAV_TAKEOFF with param7 = 1.0 (an AMSL altitude 487 m below home, MAVProxy's
    `takeoff 1`) is accepted, raised to MIS_TAKEOFF_ALT with PX4's STATUSTEXT, and flown;
  * MAVSDK's do_orbit(absolute_altitude_m = ...) is read as AMSL (MAVSDK sends it in
    frame GLOBAL_RELATIVE_ALT, PX4 reads it as AMSL): called while hovering at 1 m, home's
    absolute altitude + 1 orbits 1 m above home, the vehicle's own absolute altitude + 1
    orbits 1 m above the hover, i.e. 2 m above home; on the asked circle, never climbing
    away;
  * the envelope flight of sitl/tests/envelope.rs over MAVLink: take off to 10 m, legs of
    15 m at 2 m/s and 30 m at 5 m/s with DO_REPOSITION, land on the spot, no warning.

The flights run at --speed 5 (as test_mavsdk.py): telemetry rates are wall-clock, so at
--speed max a whole hold can fit between two samples. Every wait is bounded in wall time and
every loop that sends is bounded in count; holds are counted in the vehicle's own time
(time_boot_ms, the simulator's clock in lockstep), never in wall time.
"""

from __future__ import annotations

import math
import os
import time

import pytest

from conftest import Sitl
from mambo_gcs import mavsdk_link
from mambo_gcs.geo import HOME_ALT_AMSL_M, global_to_ned, ned_to_global
from mambo_gcs.pymavlink_link import mavlink, recv_from_target
from mambo_gcs.truth import Truth

SPEED = "5"
NAN = float("nan")
# PX4 custom_mode (main << 16 | sub << 24), docs/mavlink.md "Flight modes".
MODE_TAKEOFF = 0x02040000
MODE_HOLD = 0x03040000
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED


# --- the simulator's truth (mambo_gcs.truth.Truth) -------------------------------------------

@pytest.fixture
def truth_sitl(tmp_path):
    """Factory: truth_sitl() -> (a running Sitl at SPEED with `--sim-log`, the log's path).
    Stop it (sitl.stop()) before reading the log; the teardown stops it too (idempotent)."""
    started = []

    def make(keep_link: bool = True):
        path = os.path.join(str(tmp_path), f"truth-{len(started)}.csv")
        s = Sitl(tmp_path, SPEED, extra_args=("--sim-log", path))
        started.append(s)
        s.connect()
        if not keep_link:
            s.disconnect()
        return s, path

    yield make
    codes = [(s, s.stop()) for s in started]
    for s, rc in codes:
        assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"


# --- pymavlink: one receive loop that keeps everything the tests look at --------------------

class Vehicle:
    """The autopilot seen through pymavlink: every STATUSTEXT, the latest heartbeat, position
    (GLOBAL_POSITION_INT, as north/east/height about home) and time_boot_ms. Every message
    goes through poll(), so no STATUSTEXT is lost while waiting for something else."""

    TYPES = ["HEARTBEAT", "STATUSTEXT", "COMMAND_ACK", "GLOBAL_POSITION_INT", "ATTITUDE",
             "PARAM_VALUE"]

    def __init__(self, mav):
        self.mav = mav
        self.ts = mav.target_system
        self.texts: list[tuple[int | None, int, str]] = []  # (time_boot_ms, severity, text)
        self.time_ms: int | None = None
        self.armed: bool | None = None
        self.mode: int | None = None
        self.modes_seen: list[int] = []
        self.ned: tuple[float, float, float] | None = None  # north, east, height above home
        self.acks: list = []
        self.params: dict[str, float] = {}

    def poll(self, wait: float) -> None:
        """Take in the messages of the next `wait` s (at least one poll)."""
        end = time.monotonic() + wait
        while True:
            m = recv_from_target(self.mav, self.TYPES, end, max(end - time.monotonic(), 0.0))
            if m is None:
                return
            if m.get_srcComponent() == 1:
                self._take(m)

    def _take(self, m) -> None:
        kind = m.get_type()
        if hasattr(m, "time_boot_ms"):
            self.time_ms = m.time_boot_ms if self.time_ms is None else max(self.time_ms,
                                                                           m.time_boot_ms)
        if kind == "HEARTBEAT" and m.type != mavlink.MAV_TYPE_GCS:
            self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = m.custom_mode
            if not self.modes_seen or self.modes_seen[-1] != m.custom_mode:
                self.modes_seen.append(m.custom_mode)
        elif kind == "STATUSTEXT":
            self.texts.append((self.time_ms, m.severity, m.text.rstrip("\x00")))
        elif kind == "COMMAND_ACK":
            self.acks.append(m)
        elif kind == "GLOBAL_POSITION_INT":
            n, e = global_to_ned(m.lat * 1e-7, m.lon * 1e-7)
            self.ned = (n, e, m.alt * 1e-3 - HOME_ALT_AMSL_M)
        elif kind == "PARAM_VALUE":
            self.params[m.param_id.rstrip("\x00")] = m.param_value

    def wait(self, what: str, predicate, timeout: float) -> None:
        """Poll until `predicate()`; fail after `timeout` s of wall time."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                pytest.fail(f"timed out after {timeout} s waiting for {what}; "
                            f"mode {self.mode and hex(self.mode)}, armed {self.armed}, "
                            f"position {self.ned}, t {self.time_ms} ms, texts {self.texts}")
            self.poll(0.1)

    def hold_for(self, seconds: float, timeout: float) -> int:
        """Wait until `seconds` of the vehicle's time have passed; the time_boot_ms reached."""
        self.wait("a first time_boot_ms", lambda: self.time_ms is not None, 5.0)
        until = self.time_ms + int(seconds * 1000)
        self.wait(f"{seconds} s of vehicle time", lambda: self.time_ms >= until, timeout)
        return self.time_ms

    def _command(self, send, command: int, tries: int = 3, wait: float = 1.5):
        """send() (a COMMAND_LONG or COMMAND_INT) until its COMMAND_ACK comes, at most
        `tries` times (a repeat within 3 s is answered without acting again)."""
        for _ in range(tries):
            self.acks.clear()
            send()
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline:
                self.poll(0.05)
                for a in self.acks:
                    if a.command == command:
                        return a
        pytest.fail(f"no COMMAND_ACK for command {command} after {tries} tries")

    def command_long(self, command: int, *params: float):
        p = list(params) + [0.0] * (7 - len(params))
        return self._command(lambda: self.mav.mav.command_long_send(
            self.ts, 1, command, 0, *p), command)

    def command_int(self, command: int, frame: int, p1: float, p2: float, p3: float,
                    p4: float, x: int, y: int, z: float):
        return self._command(lambda: self.mav.mav.command_int_send(
            self.ts, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z), command)

    def set_interval(self, message_id: int, hz: float) -> None:
        ack = self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 / hz)
        assert ack.result == ACCEPTED, ack

    def read_param(self, name: str, tries: int = 5) -> float:
        for _ in range(tries):
            self.mav.mav.param_request_read_send(self.ts, 1, name.encode("ascii"), -1)
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline and name not in self.params:
                self.poll(0.05)
            if name in self.params:
                return self.params[name]
        pytest.fail(f"no PARAM_VALUE for {name} after {tries} requests")

    def arm(self, tries: int = 40) -> None:
        """Arm; while the estimate is not valid yet (TEMPORARILY_REJECTED) try again every
        0.5 s, at most `tries` times."""
        for _ in range(tries):
            ack = self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if ack.result == ACCEPTED:
                self.wait("the armed heartbeat", lambda: self.armed is True, 5.0)
                return
            assert ack.result == TEMPORARILY_REJECTED, f"arming refused: {ack}"
            self.poll(0.5)
        pytest.fail(f"arming not accepted after {tries} tries")

    def wait_takeoff_done(self, timeout: float) -> int:
        """Wait for Takeoff mode, then Hold (the take-off reached its altitude); the
        time_boot_ms of the first message in Hold."""
        self.wait("Takeoff mode", lambda: MODE_TAKEOFF in self.modes_seen, 10.0)
        self.wait("Hold after the take-off",
                  lambda: self.modes_seen[-1] == MODE_HOLD
                  and MODE_TAKEOFF in self.modes_seen[:-1], timeout)
        return self.time_ms

    def wait_disarmed(self, timeout: float) -> None:
        self.wait("disarmed (HEARTBEAT armed bit cleared)", lambda: self.armed is False,
                  timeout)


def _vehicle(s) -> Vehicle:
    v = Vehicle(s.mav)
    # Position and time more often than PX4's "normal" 5 Hz (wall), as a GCS may ask.
    v.set_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 25.0)
    return v


# --- 1. NAV_TAKEOFF below home --------------------------------------------------------------

def test_nav_takeoff_below_home_climbs_to_mis_takeoff_alt_and_says_so(truth_sitl):
    """COMMAND_LONG NAV_TAKEOFF, param7 = 1.0 m AMSL (487 m below home): ACCEPTED, the
    critical STATUSTEXT "Using minimum takeoff altitude: 1.00 m", a climb to MIS_TAKEOFF_ALT
    (read with PARAM_REQUEST_READ) held within 0.1 m in truth, then NAV_LAND and disarm."""
    s, log = truth_sitl()
    v = _vehicle(s)
    takeoff_alt = v.read_param("MIS_TAKEOFF_ALT")
    assert takeoff_alt == pytest.approx(1.0), "MIS_TAKEOFF_ALT is not its default"
    v.arm()
    ack = v.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 1.0)
    assert ack.result == ACCEPTED, ack
    want = f"Using minimum takeoff altitude: {takeoff_alt:.2f} m"
    v.wait(repr(want), lambda: any(t == want for _, _, t in v.texts), 10.0)
    severity = next(sev for _, sev, t in v.texts if t == want)
    assert severity == mavlink.MAV_SEVERITY_CRITICAL, (severity, v.texts)
    t_hold = v.wait_takeoff_done(30.0)
    t_land = v.hold_for(5.0, 20.0)
    ack = v.command_long(mavlink.MAV_CMD_NAV_LAND)
    assert ack.result == ACCEPTED, ack
    v.wait_disarmed(40.0)
    assert s.stop() == 0
    truth = Truth(log)

    held = [truth.h[k] for k in truth.indices(t_hold * 1e-3, t_land * 1e-3)]
    assert len(held) > 500, f"{len(held)} truth rows in the hold"
    worst = max(abs(h - takeoff_alt) for h in held)
    peak = max(truth.h)
    print(f"take-off to MIS_TAKEOFF_ALT {takeoff_alt:.2f} m: held {min(held):.3f}.."
          f"{max(held):.3f} m (worst {worst * 1e3:.0f} mm) over "
          f"{(t_land - t_hold) * 1e-3:.1f} s, peak {peak:.3f} m, "
          f"final height {truth.h[-1]:.3f} m; texts {v.texts}")
    assert worst <= 0.1, f"held {min(held):.3f}..{max(held):.3f} m for {takeoff_alt} m"
    assert peak <= takeoff_alt + 0.1
    assert truth.h[-1] < 0.05, f"not on the ground: {truth.h[-1]:.3f} m"
    assert v.armed is False


# --- 2. MAVSDK do_orbit at an absolute altitude ---------------------------------------------

ORBIT_RADIUS_M = 0.5
ORBIT_SPEED_M_S = 0.5


def _turned(points, centre) -> float:
    """Turns flown about `centre` (+ = clockwise seen from above: N -> E -> S -> W)."""
    bearings = [math.atan2(e - centre[1], n - centre[0]) for n, e in points]
    return sum((b - a + math.pi) % (2 * math.pi) - math.pi
               for a, b in zip(bearings, bearings[1:])) / (2 * math.pi)


def _mavsdk_orbit(truth_sitl, altitude_from: str) -> dict:
    """Take off to 1 m with MAVSDK (set_takeoff_altitude(1.0), arm, takeoff), then
    do_orbit(radius 0.5 m, 0.5 m/s, HOLD_FRONT_TO_CIRCLE_CENTER, centre 0.5 m north of the
    hover point, so the vehicle starts on the circle, absolute_altitude_m = telemetry home's
    (`altitude_from` "home") or position's ("position") absolute_altitude_m + 1), orbit
    2.5 turns as counted on MAVSDK's position, land; what the truth shows.

    The radius is a 0.5 m circle about the commanded centre; the orbit follower flies it at
    about 0.3 m/s whatever the speed asked (its lookahead sets the speed): not asserted."""
    from mavsdk.plugins.action import Action, OrbitYawBehavior
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    mavsdk_link.quiet_mavsdk_logs()
    s, log = truth_sitl(keep_link=False)
    with mavsdk_link.connect(s.api_url, 15) as system:
        action, tel = Action(system), Telemetry(system)
        mavsdk_link.wait_for("a position estimate",
                             lambda: math.isfinite(tel.position().latitude_deg), 30)
        action.set_takeoff_altitude(1.0)

        def armed() -> bool:
            try:
                action.arm()
            except Exception:  # ActionError while the estimator is not ready: try again
                return False
            return True

        mavsdk_link.wait_for("arming accepted", armed, 30, period=0.5)
        action.takeoff()

        def hovering() -> bool:
            p = tel.position()
            return (tel.in_air() and tel.flight_mode() == FlightMode.HOLD
                    and abs(p.relative_altitude_m - 1.0) < 0.1)

        mavsdk_link.wait_for("in the air, holding at 1 m", hovering, 30)
        home, pos = tel.home(), tel.position()
        base = home.absolute_altitude_m if altitude_from == "home" else pos.absolute_altitude_m
        n, e = global_to_ned(pos.latitude_deg, pos.longitude_deg)
        centre_lat, centre_lon = ned_to_global(n + 0.5, e)
        altitude = base + 1.0
        t_orbit = tel.attitude_euler().timestamp_us
        action.do_orbit(radius_m=ORBIT_RADIUS_M, velocity_ms=ORBIT_SPEED_M_S,
                        yaw_behavior=OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER,
                        latitude_deg=centre_lat, longitude_deg=centre_lon,
                        absolute_altitude_m=altitude)
        centre = global_to_ned(centre_lat, centre_lon)
        track = []

        def two_turns() -> bool:
            p = tel.position()
            track.append(global_to_ned(p.latitude_deg, p.longitude_deg))
            return _turned(track, centre) >= 2.5

        mavsdk_link.wait_for("2.5 turns of the orbit (MAVSDK position)", two_turns, 60)
        t_land = tel.attitude_euler().timestamp_us
        action.land()
        mavsdk_link.wait_for("disarmed", lambda: not tel.armed(), 60)
        disarmed = not tel.armed()
    assert s.stop() == 0
    truth = Truth(log)

    target_h = altitude - HOME_ALT_AMSL_M  # the truth's origin is home, 488 m AMSL
    rows = truth.indices(t_orbit * 1e-6, t_land * 1e-6)
    radial = {k: math.hypot(truth.n[k] - centre[0], truth.e[k] - centre[1]) - ORBIT_RADIUS_M
              for k in rows}
    # The radius from the first row within 5 cm of the circle (sitl/tests/
    # paper_flights_inprocess.rs), the height from the first within 5 cm of the asked one
    # (the climb to it done), the turns from the later of the two; all up to the landing.
    first_on = next((k for k in rows if abs(radial[k]) < 0.05), None)
    first_at = next((k for k in rows if abs(truth.h[k] - target_h) < 0.05), None)
    assert first_on is not None, "never within 5 cm of the circle"
    assert first_at is not None, f"never within 5 cm of {target_h:.3f} m"
    circle, level = range(first_on, rows.stop), range(first_at, rows.stop)
    first = max(first_on, first_at)
    on = range(first, rows.stop)
    out = {
        "home_amsl": home.absolute_altitude_m, "hover_amsl": pos.absolute_altitude_m,
        "altitude_amsl": altitude, "target_h": target_h,
        "rms": math.sqrt(sum(radial[k] ** 2 for k in circle) / len(circle)),
        "mean_radial": sum(radial[k] for k in circle) / len(circle),
        "h_min": min(truth.h[k] for k in level), "h_max": max(truth.h[k] for k in level),
        "turns": _turned([(truth.n[k], truth.e[k]) for k in on], centre),
        "joined_s": truth.t[first] - t_orbit * 1e-6, "on_s": truth.t[on[-1]] - truth.t[first],
        "path_m": sum(math.hypot(truth.n[k] - truth.n[k - 1], truth.e[k] - truth.e[k - 1])
                      for k in on[1:]),
        "peak": max(truth.h), "final_h": truth.h[-1], "disarmed": disarmed,
    }
    print(f"do_orbit from {altitude_from} ({base:.3f} m AMSL) + 1 = {altitude:.3f} m AMSL "
          f"-> {target_h:.3f} m above home: on the circle at that height "
          f"{out['joined_s']:.1f} s after the command, for {out['on_s']:.1f} s "
          f"({out['turns']:.2f} turns, mean ground speed {out['path_m'] / out['on_s']:.2f} "
          f"m/s); radius error RMS "
          f"{out['rms'] * 1e3:.1f} mm (mean {out['mean_radial'] * 1e3:+.1f} mm); height "
          f"{out['h_min']:.3f}..{out['h_max']:.3f} m; peak {out['peak']:.3f} m; home "
          f"{out['home_amsl']:.3f}, hover {out['hover_amsl']:.3f} m AMSL")
    return out


def _check_orbit(o: dict, above_home_m: float) -> None:
    assert o["target_h"] == pytest.approx(above_home_m, abs=0.1), o
    assert o["h_min"] >= o["target_h"] - 0.15 and o["h_max"] <= o["target_h"] + 0.15, o
    assert o["rms"] <= 0.05, o
    assert o["turns"] >= 1.5, o  # clockwise (+ radius), at least 1.5 turns on the circle
    assert o["peak"] < 3.0, o
    assert o["disarmed"] and o["final_h"] < 0.05, o


def test_mavsdk_do_orbit_at_home_absolute_altitude_plus_one_orbits_one_metre_above_home(
        truth_sitl):
    """Hovering at 1 m, do_orbit(absolute_altitude_m = telemetry home's absolute altitude
    + 1) = 489 m AMSL. In truth: the height stays within 0.15 m of 1 m above home from the
    first time within 5 cm of it; the radius error about the commanded centre has an RMS
    <= 5 cm from the first time within 5 cm of the circle; >= 1.5 clockwise turns on the
    circle at that height; never above 3 m; then it lands and disarms."""
    _check_orbit(_mavsdk_orbit(truth_sitl, "home"), 1.0)


def test_mavsdk_do_orbit_at_own_absolute_altitude_plus_one_orbits_one_metre_above_the_hover(
        truth_sitl):
    """Hovering at 1 m, do_orbit(absolute_altitude_m = telemetry position's absolute
    altitude + 1), i.e. 1 m above where it hovers (~490 m AMSL): the altitude is AMSL, so
    the vehicle climbs and orbits 2 m above home, not 1 m. In truth: the height stays within
    0.15 m of (asked AMSL - 488 m) ~ 2 m from the first time within 5 cm of it; the radius
    error about the commanded centre has an RMS <= 5 cm from the first time within 5 cm of
    the circle; >= 1.5 clockwise turns on the circle at that height; never above 3 m; then
    it lands and disarms."""
    _check_orbit(_mavsdk_orbit(truth_sitl, "position"), 2.0)


# --- 3. The envelope flight ------------------------------------------------------------------

ENVELOPE_ALT_M = 10.0
# (north, east) of each leg's end, and its ground speed (DO_REPOSITION param1).
LEGS = [((15.0, 0.0), 2.0), ((15.0, 30.0), 5.0)]


def test_envelope_flight_10_m_up_legs_at_2_and_5_m_s_lands_on_the_spot(truth_sitl):
    """NAV_TAKEOFF to home + 10 m AMSL (498 m), hold 10 s; DO_REPOSITION (COMMAND_INT,
    GLOBAL_INT, 498 m AMSL) 15 m north at 2 m/s, hold 3 s; 30 m east at 5 m/s, hold 3 s;
    NAV_LAND. Truth: holds within 0.3 m of 10 m, mean ground speed over the middle 40 % of
    each leg within 10 % of 2 and 5 m/s, touchdown within 1 m of (15 N, 30 E); no STATUSTEXT
    of severity WARNING or worse; disarmed."""
    s, log = truth_sitl()
    v = _vehicle(s)
    target_amsl = HOME_ALT_AMSL_M + ENVELOPE_ALT_M
    v.arm()
    ack = v.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, target_amsl)
    assert ack.result == ACCEPTED, ack
    holds = [(v.wait_takeoff_done(60.0), None)]
    legs = []  # (time_boot_ms of the command, of the arrival)
    for (north, east), speed in LEGS:
        t_cmd = v.hold_for(10.0 if not legs else 3.0, 30.0)
        holds[-1] = (holds[-1][0], t_cmd)
        lat, lon = ned_to_global(north, east)
        ack = v.command_int(mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_GLOBAL_INT,
                            speed, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, NAN,
                            round(lat * 1e7), round(lon * 1e7), target_amsl)
        assert ack.result == ACCEPTED, ack

        def there() -> bool:
            return v.ned is not None and math.hypot(v.ned[0] - north, v.ned[1] - east) < 0.3

        v.wait(f"within 0.3 m of ({north}, {east})", there, 40.0)
        legs.append((t_cmd, v.time_ms))
        holds.append((v.time_ms, None))
    t_land = v.hold_for(3.0, 20.0)
    holds[-1] = (holds[-1][0], t_land)
    ack = v.command_long(mavlink.MAV_CMD_NAV_LAND)
    assert ack.result == ACCEPTED, ack
    v.wait_disarmed(60.0)
    assert s.stop() == 0
    truth = Truth(log)

    hold_err = []
    for a, b in holds:
        rows = truth.indices(a * 1e-3, b * 1e-3)
        assert len(rows) > 400, f"{len(rows)} truth rows in the hold {a}..{b} ms"
        hold_err.append(max(abs(truth.h[k] - ENVELOPE_ALT_M) for k in rows))
    speeds = []
    start = (0.0, 0.0)
    for ((to, _), (t_cmd, t_arr)) in zip(LEGS, legs):
        d = (to[0] - start[0], to[1] - start[1])
        length = math.hypot(*d)
        u = (d[0] / length, d[1] / length)
        rows = truth.indices(t_cmd * 1e-3, t_arr * 1e-3)

        def passing(f: float) -> float:
            k = next((k for k in rows
                      if (truth.n[k] - start[0]) * u[0] + (truth.e[k] - start[1]) * u[1]
                      >= f * length), None)
            assert k is not None, f"never passed {f:.0%} of the leg to {to}"
            return truth.t[k]

        speeds.append(0.4 * length / (passing(0.7) - passing(0.3)))
        start = to
    spot = LEGS[-1][0]
    touchdown = math.hypot(truth.n[-1] - spot[0], truth.e[-1] - spot[1])
    alarms = [t for t in v.texts if t[1] <= mavlink.MAV_SEVERITY_WARNING]
    print(f"envelope flight: hold altitude worst {[round(x, 3) for x in hold_err]} m "
          f"(holds {[(round(a / 1e3, 1), round(b / 1e3, 1)) for a, b in holds]} s), leg "
          f"speeds {speeds[0]:.3f} / {speeds[1]:.3f} m/s, touchdown {touchdown:.3f} m from "
          f"the spot (final {truth.n[-1]:.2f} N {truth.e[-1]:.2f} E {truth.h[-1]:.3f} m), "
          f"peak {max(truth.h):.3f} m; texts {v.texts}")
    assert not alarms, alarms
    assert max(hold_err) <= 0.3, hold_err
    for got, (_, want) in zip(speeds, LEGS):
        assert abs(got / want - 1.0) <= 0.1, f"flew {got:.3f} m/s for {want} m/s"
    assert touchdown <= 1.0, f"touched down {touchdown:.3f} m from {spot}"
    assert truth.h[-1] < 0.05 and v.armed is False
