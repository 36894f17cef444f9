#!/usr/bin/env python3
"""Offboard with MAVSDK 4.1.0's native binding: the five flows of MAVSDK-Python's offboard
examples (position NED, velocity NED, velocity body, position + velocity, attitude), flown
at the Mambo's scale, each with a measured tracking figure.

Usage:
    python gcs-scripts/offboard.py [--connect udpin://127.0.0.1:14540]
        [--flow {position,velocity,velocity_body,position_velocity,attitude,all}]
        [--one-flight] [--sim-log FILE] [--alt 5.0] [--side 5.0] [--timeout 300] [--json]

Each flow: arm, an initial setpoint, Offboard.start() (MAVSDK streams the last setpoint at
20 Hz), up to --alt, then
  * position: the corners of a --side square, Offboard.set_position_ned, 10 s each;
  * velocity: set_velocity_ned 1 m/s north for 4 s, 1 m/s east for 4 s, stop;
  * velocity_body: set_velocity_body 1 m/s forward turning at 20 deg/s for 8 s, stop;
  * position_velocity: set_position_velocity_ned along a 5 m line north at 1 m/s, the
    position setpoint moving with the vehicle's clock, the velocity as feed-forward;
  * attitude: set_attitude roll +8, roll -8, pitch +8, level, 1.5 s each, at the thrust
    that holds the height (0.473 / (cos roll cos pitch)), then velocity 0;
then back to a position hold, Offboard.stop() (Hold), Action.land(), on the ground and
disarmed. `--flow all` (the default) flies the five one after the other, each its own
flight, or in one flight with --one-flight (one take-off and one landing). Each flow keeps
the heading it starts with.

Every duration is the vehicle's (time_boot_ms of ATTITUDE, the simulator's clock in
lockstep), so the flows are the same at any `sitl up --speed`. The figures
(mambo_gcs.offboard_flows) are measured on the vehicle's estimate (MAVSDK telemetry) and, with
--sim-log FILE (the file given to `sitl up --sim-log FILE`), on the simulator's truth;
they are printed and returned, with the issue's bars.

Functions (Flight, fly_position, fly_velocity, fly_velocity_body, fly_position_velocity,
fly_attitude, fly_flows, fly) are importable; the classic-API twin is offboard_classic.py.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import (Attitude, Offboard, PositionNedYaw, VelocityBodyYawspeed,
                                     VelocityNedYaw)
from mavsdk.plugins.telemetry import Telemetry

from mambo_gcs import mavsdk_link, offboard_flows as flows
from mambo_gcs.mavsdk_link import FlightError

POLL_S = 0.05


class Flight:
    """One vehicle flown in Offboard through MAVSDK 4.1: its plugins, its clock, the estimate
    samples (`estimate`), the truth log if one is given (`truth`), and whether it flies.
    Every wait is bounded by `timeout` wall seconds and a count of polls."""

    def __init__(self, system, sim_log: str | None = None, timeout: float = 300.0, log=print):
        self.action, self.offboard = Action(system), Offboard(system)
        self.telemetry = Telemetry(system)
        self.truth = flows.TruthLog(sim_log) if sim_log else None
        self.estimate = flows.Track()
        self.timeout, self.log = timeout, log
        self.flying = False
        self.seen_in_air = False
        self.heading_deg = 0.0
        # The autopilot's STATUSTEXTs: (vehicle time, text), logged as they come.
        self.texts: list[tuple[float, str]] = []
        self._incoming: list[str] = []
        self._texts_reported = 0
        self._now = -math.inf
        self.telemetry.subscribe_status_text(lambda st, _ud: self._incoming.append(st.text))

    # --- what the vehicle says ---
    def now(self) -> float:
        """The vehicle's time, s (time_boot_ms of the latest ATTITUDE)."""
        return self.telemetry.attitude_euler().timestamp_us * 1e-6

    def ned(self) -> tuple[float, float, float]:
        """The position estimate, NED m (telemetry position_velocity_ned)."""
        p = self.telemetry.position_velocity_ned().position
        return p.north_m, p.east_m, p.down_m

    def yaw_deg(self) -> float:
        return self.telemetry.attitude_euler().yaw_deg

    def sample(self) -> None:
        """Add the latest estimate to `estimate`; remember in_air(); log new STATUSTEXTs."""
        while self._incoming:
            text = self._incoming.pop(0)
            self.texts.append((self._now, text))
            self.log(f"autopilot: {text}")
        a = self.telemetry.attitude_euler()
        self._now = a.timestamp_us * 1e-6
        pv = self.telemetry.position_velocity_ned()
        p, v = pv.position, pv.velocity
        self.estimate.add(a.timestamp_us * 1e-6, p.north_m, p.east_m, p.down_m, v.north_m_s,
                          v.east_m_s, v.down_m_s, math.radians(a.roll_deg),
                          math.radians(a.pitch_deg), math.radians(a.yaw_deg))
        self.seen_in_air |= self.telemetry.in_air()

    # --- waiting, in vehicle time ---
    def fly_while(self, what: str, busy) -> float:
        """Sample every POLL_S while `busy()`; the vehicle time when it stops being."""
        deadline = time.monotonic() + self.timeout
        for _ in range(int(self.timeout / POLL_S) + 1):
            self.sample()
            if not busy():
                return self.now()
            if time.monotonic() > deadline:
                break
            time.sleep(POLL_S)
        raise FlightError(f"timed out after {self.timeout} s waiting for {what}")

    def fly_for(self, seconds: float) -> float:
        """Sample for `seconds` of vehicle time; the vehicle time at the end."""
        t_end = self.now() + seconds
        return self.fly_while(f"{seconds} s of vehicle time", lambda: self.now() < t_end)

    def fly_to(self, sp: tuple[float, float, float], yaw_deg: float = 0.0) -> None:
        """set_position_ned(sp, yaw) and wait until the estimate is there and still."""
        self.offboard.set_position_ned(PositionNedYaw(*sp, yaw_deg))

        def moving() -> bool:
            pv = self.telemetry.position_velocity_ned()
            p, v = pv.position, pv.velocity
            return not flows.settled((p.north_m, p.east_m, p.down_m),
                                     (v.north_m_s, v.east_m_s, v.down_m_s), self.yaw_deg(),
                                     sp, yaw_deg)
        self.fly_while(f"the vehicle at {sp}, yaw {yaw_deg}", moving)
        self.fly_for(flows.SETTLE_S)

    # --- the phases every flow shares ---
    def start(self, alt: float) -> tuple[float, float, float]:
        """Hover in Offboard `alt` m above home where the vehicle is, keeping its heading
        (`heading_deg`, which the flow then flies): on the ground, arm, an initial setpoint,
        offboard.start() (as MAVSDK's examples), climb; in the air, go to that height.
        Returns the hover point (NED)."""
        if not self.flying:
            mavsdk_link.wait_for("a position estimate", lambda: all(
                math.isfinite(x) for x in (*self.ned(), self.yaw_deg())), min(self.timeout, 30))
        n, e, _ = self.ned()
        self.heading_deg = flows.heading(self.yaw_deg())
        if not self.flying:
            self.action.arm()
            self.log("armed")
            self.offboard.set_position_ned(PositionNedYaw(n, e, 0.0, self.heading_deg))
            self.offboard.start()
            self.log("offboard started")
            self.flying, self.seen_in_air = True, False
        sp = (n, e, -alt)
        self.log(f"hover at {flows.fmt(sp)}, heading {self.heading_deg:.0f} deg")
        self.fly_to(sp, self.heading_deg)
        return sp

    def stop_and_hold(self, alt: float, yaw_deg: float | None = None) -> float:
        """Velocity 0 for STOP_S, then a position hold at the estimate's north/east, `alt` m
        up, for HOLD_S, heading `yaw_deg` (None: the current heading); the vehicle time at
        the start of the stop."""
        yaw = flows.heading(self.yaw_deg()) if yaw_deg is None else yaw_deg
        self.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, yaw))
        t = self.now()
        self.fly_for(flows.STOP_S)
        n, e, _ = self.ned()
        self.offboard.set_position_ned(PositionNedYaw(n, e, -alt, yaw))
        self.log(f"hold at {flows.fmt((n, e, -alt))}")
        self.fly_for(flows.HOLD_S)
        return t

    def land(self) -> None:
        """Offboard.stop() (Hold), Action.land(), wait until landed and disarmed."""
        self.offboard.stop()
        self.log("offboard stopped")
        self.action.land()
        self.log("landing")

        def landed() -> bool:
            self.seen_in_air |= self.telemetry.in_air()
            return self.seen_in_air and not self.telemetry.in_air()
        mavsdk_link.wait_for("in_air() true, then false", landed, self.timeout)
        mavsdk_link.wait_for("disarmed", lambda: not self.telemetry.armed(), self.timeout)
        self.flying = False
        self.log("landed and disarmed")

    def finish(self, flow: str, plan: dict, land: bool) -> dict:
        """Land if asked, then the flow's figures on the estimate and (with a truth log) on
        the truth, printed; returns {"flow", "plan", "estimate", "truth", "misses", "texts"
        (the STATUSTEXTs since the last flow)}."""
        if land:
            self.land()
        if self.truth is not None:
            t = plan["t_end"]
            mavsdk_link.wait_for(f"the truth log up to {t:.2f} s", lambda: self.truth.covers(t),
                                 min(self.timeout, flows.TRUTH_WAIT_S), period=0.2)
        self.sample()
        texts, self._texts_reported = self.texts[self._texts_reported:], len(self.texts)
        return flows.result(flow, plan, self.estimate, self.truth, self.log, texts)


# --- the flows --------------------------------------------------------------------------------

def fly_position(f: Flight, alt: float = 5.0, side: float = 5.0,
                 hold_s: float = flows.POSITION_HOLD_S, land: bool = True) -> dict:
    """MAVSDK's offboard_position_ned at the Mambo's scale: the corners of a `side` square
    `alt` m up, a set_position_ned each `hold_s` s. Figure: the error at each hold's end."""
    f.start(alt)
    holds = []
    for n, e in flows.square(side):
        sp = (n, e, -alt)
        f.offboard.set_position_ned(PositionNedYaw(n, e, -alt, f.heading_deg))
        t0 = f.now()
        f.log(f"setpoint {flows.fmt(sp)}")
        t1 = f.fly_for(hold_s)
        holds.append({"setpoint": sp, "t0": t0, "t1": t1})
    return f.finish("position", {"holds": holds, "t_end": t1}, land)


def fly_velocity(f: Flight, alt: float = 5.0, legs=flows.VELOCITY_LEGS,
                 land: bool = True) -> dict:
    """MAVSDK's offboard_velocity_ned: set_velocity_ned for each (velocity NED, seconds) of
    `legs`, then stop. Figure: the velocity error on each leg after 1 s."""
    f.start(alt)
    done = []
    for velocity, seconds in legs:
        f.offboard.set_velocity_ned(VelocityNedYaw(*velocity, f.heading_deg))
        t0 = f.now()
        f.log(f"velocity {flows.fmt(velocity)} m/s for {seconds} s")
        t1 = f.fly_for(seconds)
        done.append({"velocity": tuple(velocity), "t0": t0, "t1": t1})
    f.stop_and_hold(alt, f.heading_deg)
    return f.finish("velocity", {"legs": done, "t_end": t1}, land)


def fly_velocity_body(f: Flight, alt: float = 5.0, forward_m_s: float = 1.0,
                      yawspeed_deg_s: float = 20.0, seconds: float = 8.0,
                      land: bool = True) -> dict:
    """MAVSDK's offboard_velocity_body: set_velocity_body(forward, 0, 0, yawspeed) for
    `seconds`, then stop. Figure: speed along the path and yaw rate against the command."""
    f.start(alt)
    f.offboard.set_velocity_body(VelocityBodyYawspeed(forward_m_s, 0.0, 0.0, yawspeed_deg_s))
    t0 = f.now()
    f.log(f"body velocity {forward_m_s} m/s forward, yaw rate {yawspeed_deg_s} deg/s "
          f"for {seconds} s")
    t1 = f.fly_for(seconds)
    f.stop_and_hold(alt)
    leg = {"forward_m_s": forward_m_s, "right_m_s": 0.0, "down_m_s": 0.0,
           "yawspeed_deg_s": yawspeed_deg_s, "t0": t0, "t1": t1}
    return f.finish("velocity_body", {"leg": leg, "t_end": t1}, land)


def fly_position_velocity(f: Flight, alt: float = 5.0, length_m: float = 5.0,
                          speed_m_s: float = 1.0, bearing_deg: float = 0.0,
                          land: bool = True) -> dict:
    """MAVSDK's offboard_position_velocity_ned: set_position_velocity_ned along a straight
    line of `length_m` at `speed_m_s` (bearing from north), the position moving along it on
    the vehicle's clock, the velocity as feed-forward; then the end point with velocity 0.
    Figure: along- and cross-track error and velocity error after 1 s."""
    n0, e0, d0 = f.start(alt)
    un, ue = math.cos(math.radians(bearing_deg)), math.sin(math.radians(bearing_deg))
    duration = length_m / speed_m_s
    yaw = f.heading_deg
    vel = VelocityNedYaw(un * speed_m_s, ue * speed_m_s, 0.0, yaw)
    f.log(f"line of {length_m} m at {speed_m_s} m/s, bearing {bearing_deg} deg")
    t0 = f.now()

    def along() -> bool:
        s = speed_m_s * min(f.now() - t0, duration)
        f.offboard.set_position_velocity_ned(PositionNedYaw(n0 + un * s, e0 + ue * s, d0, yaw),
                                             vel)
        return s < length_m
    t1 = f.fly_while("the end of the line", along)
    end = (n0 + un * length_m, e0 + ue * length_m, d0)
    f.offboard.set_position_velocity_ned(PositionNedYaw(*end, yaw),
                                         VelocityNedYaw(0.0, 0.0, 0.0, yaw))
    f.log(f"hold at {flows.fmt(end)}")
    f.fly_for(flows.HOLD_S)
    line = {"start": (n0, e0, d0), "direction": (un, ue), "speed_m_s": speed_m_s,
            "length_m": length_m, "t0": t0, "t1": t1}
    return f.finish("position_velocity", {"line": line, "t_end": t1}, land)


def fly_attitude(f: Flight, alt: float = 5.0, steps=flows.ATTITUDE_STEPS,
                 step_s: float = flows.ATTITUDE_STEP_S, land: bool = True) -> dict:
    """MAVSDK's offboard_attitude at the Mambo's scale: from a hover, set_attitude for each
    (roll, pitch) of `steps` (deg, at the heading held), `step_s` s each, at the thrust that
    holds the height; then velocity 0 and a position hold. Figure: roll and pitch error
    after 0.5 s of each step."""
    f.start(alt)
    done = []
    for roll, pitch in steps:
        thrust = flows.attitude_thrust(roll, pitch)
        f.offboard.set_attitude(Attitude(roll, pitch, f.heading_deg, thrust))
        t0 = f.now()
        f.log(f"attitude roll {roll:+} pitch {pitch:+} deg, thrust {thrust:.3f}")
        t1 = f.fly_for(step_s)
        done.append({"roll_deg": roll, "pitch_deg": pitch, "yaw_deg": f.heading_deg,
                     "thrust": thrust, "t0": t0, "t1": t1})
    f.stop_and_hold(alt, f.heading_deg)
    return f.finish("attitude", {"steps": done, "t_end": t1}, land)


FLY = {"position": fly_position, "velocity": fly_velocity, "velocity_body": fly_velocity_body,
       "position_velocity": fly_position_velocity, "attitude": fly_attitude}


def fly_flows(system, which=flows.FLOWS, one_flight: bool = False, sim_log: str | None = None,
              alt: float = 5.0, side: float = 5.0, timeout: float = 300.0,
              log=print) -> dict:
    """Fly the flows `which` (names of offboard_flows.FLOWS) in order, each its own flight
    or all in one (`one_flight`). Returns {flow: its result (Flight.finish)}."""
    f = Flight(system, sim_log, timeout, log)
    out = {}
    for i, name in enumerate(which):
        log(f"--- {name}")
        land = not one_flight or i == len(which) - 1
        kwargs = {"side": side} if name == "position" else {}
        out[name] = FLY[name](f, alt=alt, land=land, **kwargs)
    return out


def fly(system, alt: float = 5.0, side: float = 5.0, hold_s: float = flows.POSITION_HOLD_S,
        timeout: float = 300.0, log=print) -> dict:
    """The first two examples in one flight: the position square, then 1 m/s east for 4 s,
    stop, land. Returns `corners` [(setpoint n, e, d), estimate error m at the end of the
    hold], `velocity_leg` the mean estimated (n, e) velocity after 1 s of the leg, `landed`,
    and the two flows' results (`position`, `velocity`)."""
    f = Flight(system, None, timeout, log)
    pos = fly_position(f, alt, side, hold_s, land=False)
    vel = fly_velocity(f, alt, legs=(((0.0, 1.0, 0.0), 4.0),), land=True)
    return {"corners": [(h["setpoint"], h["error_m"]) for h in pos["estimate"]["holds"]],
            "velocity_leg": vel["estimate"]["legs"][0]["mean"][:2],
            "landed": not f.flying, "seen_in_air": f.seen_in_air,
            "position": pos, "velocity": vel}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default=mavsdk_link.DEFAULT_URL,
                    help="autopilot URL (default %(default)s)")
    flows.add_arguments(ap)
    args = ap.parse_args(argv)
    mavsdk_link.quiet_mavsdk_logs()
    try:
        with mavsdk_link.connect(args.connect, min(args.timeout, 30.0)) as system:
            out = fly_flows(system, flows.selected(args.flow), args.one_flight, args.sim_log,
                            args.alt, args.side, args.timeout)
    except Exception as e:  # noqa: BLE001 - the command line reports any failure
        print(f"offboard: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    flows.summary(out, print)
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
