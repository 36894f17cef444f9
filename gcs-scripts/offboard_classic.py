#!/usr/bin/env python3
"""Offboard with the classic asyncio MAVSDK-Python API (`System()`): the five flows of
MAVSDK-Python's offboard examples (position NED, velocity NED, velocity body, position +
velocity, attitude), flown at the Mambo's scale, each with a measured tracking figure.

Usage:
    python gcs-scripts/offboard_classic.py [--connect udpin://127.0.0.1:14540]
        [--flow {position,velocity,velocity_body,position_velocity,attitude,all}]
        [--one-flight] [--sim-log FILE] [--alt 5.0] [--side 5.0] [--timeout 300] [--json]
        [--mavsdk-server HOST:PORT]

As the examples: arm, send an initial setpoint, offboard.start() (DO_SET_MODE 6 after the
setpoint stream has run; MAVSDK streams the last setpoint at 20 Hz), up to --alt, then
  * position: the corners of a --side square, offboard.set_position_ned, 10 s each;
  * velocity: set_velocity_ned 1 m/s north for 4 s, 1 m/s east for 4 s, stop;
  * velocity_body: set_velocity_body 1 m/s forward turning at 20 deg/s for 8 s, stop;
  * position_velocity: set_position_velocity_ned along a 5 m line north at 1 m/s, the
    position setpoint moving with the vehicle's clock, the velocity as feed-forward;
  * attitude: set_attitude roll +8, roll -8, pitch +8, level, 1.5 s each, at the thrust
    that holds the height (0.473 / (cos roll cos pitch)), then velocity 0;
then back to a position hold, offboard.stop() (Hold), action.land(), on the ground and
disarmed. `--flow all` (the default) flies the five one after the other, each its own
flight, or in one flight with --one-flight (one take-off and one landing). Each flow keeps
the heading it starts with.

Every duration is the vehicle's (ATTITUDE's time_boot_ms through telemetry.attitude_euler,
the simulator's clock in lockstep), so the flows are the same at any `sitl up --speed`. The
figures (mambo_gcs.offboard_flows) are measured on the vehicle's estimate (telemetry
position_velocity_ned and attitude_euler) and, with --sim-log FILE (the file given to
`sitl up --sim-log FILE`), on the simulator's truth; they are printed and returned, with the
issue's bars.

Functions (Flight, fly_position, fly_velocity, fly_velocity_body, fly_position_velocity,
fly_attitude, fly_flows, fly) are importable and are coroutines (Flight is an async context
manager); the MAVSDK 4.1 twin is offboard.py.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import time

from mavsdk_grpc.offboard import Attitude, PositionNedYaw, VelocityBodyYawspeed, VelocityNedYaw

from mambo_gcs import classic_link, offboard_flows as flows
from mambo_gcs.mavsdk_link import FlightError

POLL_S = 0.05


class Flight:
    """One vehicle flown in Offboard through the classic API: its System, its clock, the
    estimate samples (`estimate`), the truth log if one is given (`truth`), and whether it
    flies. `async with Flight(drone) as f:` follows the telemetry for the block. Every wait
    is bounded by `timeout` wall seconds and a count of polls."""

    def __init__(self, drone, sim_log: str | None = None, timeout: float = 300.0, log=print):
        self.drone = drone
        self.action, self.offboard = drone.action, drone.offboard
        self.truth = flows.TruthLog(sim_log) if sim_log else None
        self.estimate = flows.Track()
        self.timeout, self.log = timeout, log
        self.flying = False
        self.heading_deg = 0.0
        self.tel = None           # classic_link.Telemetry: in_air, armed, flight mode
        self.attitude = None      # the latest telemetry.attitude_euler()
        self.pv = None            # the latest telemetry.position_velocity_ned()
        self._watching = None
        self._tasks: list[asyncio.Task] = []
        # The autopilot's STATUSTEXTs: (vehicle time, text), logged as they come.
        self.texts: list[tuple[float, str]] = []
        self._texts_reported = 0

    async def __aenter__(self) -> "Flight":
        self._watching = classic_link.watching(self.drone)
        self.tel = await self._watching.__aenter__()

        async def attitude():
            async for a in self.drone.telemetry.attitude_euler():
                self.attitude = a

        async def position_velocity():
            async for pv in self.drone.telemetry.position_velocity_ned():
                self.pv = pv

        async def status_text():
            async for st in self.drone.telemetry.status_text():
                self.texts.append((self.now(), st.text))
                self.log(f"autopilot: {st.text}")
        self._tasks = [asyncio.create_task(attitude()),
                       asyncio.create_task(position_velocity()),
                       asyncio.create_task(status_text())]
        return self

    async def __aexit__(self, *exc) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        await self._watching.__aexit__(*exc)

    # --- what the vehicle says ---
    def now(self) -> float:
        """The vehicle's time, s (time_boot_ms of the latest ATTITUDE)."""
        return self.attitude.timestamp_us * 1e-6 if self.attitude else -math.inf

    def ned(self) -> tuple[float, float, float]:
        """The position estimate, NED m (telemetry position_velocity_ned)."""
        if self.pv is None:
            return math.nan, math.nan, math.nan
        p = self.pv.position
        return p.north_m, p.east_m, p.down_m

    def yaw_deg(self) -> float:
        return self.attitude.yaw_deg if self.attitude else math.nan

    @property
    def seen_in_air(self) -> bool:
        return self.tel.seen_in_air

    def sample(self) -> None:
        """Add the latest estimate to `estimate`."""
        a, pv = self.attitude, self.pv
        if a is None or pv is None:
            return
        p, v = pv.position, pv.velocity
        self.estimate.add(a.timestamp_us * 1e-6, p.north_m, p.east_m, p.down_m, v.north_m_s,
                          v.east_m_s, v.down_m_s, math.radians(a.roll_deg),
                          math.radians(a.pitch_deg), math.radians(a.yaw_deg))

    # --- waiting, in vehicle time ---
    async def fly_while(self, what: str, busy) -> float:
        """Sample every POLL_S while `await busy()`; the vehicle time when it stops being."""
        deadline = time.monotonic() + self.timeout
        for _ in range(int(self.timeout / POLL_S) + 1):
            self.sample()
            if not await busy():
                return self.now()
            if time.monotonic() > deadline:
                break
            await asyncio.sleep(POLL_S)
        raise FlightError(f"timed out after {self.timeout} s waiting for {what}")

    async def fly_for(self, seconds: float) -> float:
        """Sample for `seconds` of vehicle time; the vehicle time at the end."""
        t_end = self.now() + seconds

        async def busy() -> bool:
            return self.now() < t_end
        return await self.fly_while(f"{seconds} s of vehicle time", busy)

    async def fly_to(self, sp: tuple[float, float, float], yaw_deg: float = 0.0) -> None:
        """set_position_ned(sp, yaw) and wait until the estimate is there and still."""
        await self.offboard.set_position_ned(PositionNedYaw(*sp, yaw_deg))

        async def moving() -> bool:
            p, v = self.pv.position, self.pv.velocity
            return not flows.settled((p.north_m, p.east_m, p.down_m),
                                     (v.north_m_s, v.east_m_s, v.down_m_s), self.yaw_deg(),
                                     sp, yaw_deg)
        await self.fly_while(f"the vehicle at {sp}, yaw {yaw_deg}", moving)
        await self.fly_for(flows.SETTLE_S)

    # --- the phases every flow shares ---
    async def start(self, alt: float) -> tuple[float, float, float]:
        """Hover in Offboard `alt` m above home where the vehicle is, keeping its heading
        (`heading_deg`, which the flow then flies): on the ground, arm, an initial setpoint,
        offboard.start() (as MAVSDK's examples), climb; in the air, go to that height.
        Returns the hover point (NED)."""
        if not self.flying:
            await classic_link.wait_until("a position estimate", lambda: all(
                math.isfinite(x) for x in (*self.ned(), self.yaw_deg(), self.now())),
                min(self.timeout, 30))
        n, e, _ = self.ned()
        self.heading_deg = flows.heading(self.yaw_deg())
        if not self.flying:
            await self.action.arm()
            self.log("armed")
            await self.offboard.set_position_ned(PositionNedYaw(n, e, 0.0, self.heading_deg))
            await self.offboard.start()
            self.log("offboard started")
            self.flying, self.tel.seen_in_air = True, False
        sp = (n, e, -alt)
        self.log(f"hover at {flows.fmt(sp)}, heading {self.heading_deg:.0f} deg")
        await self.fly_to(sp, self.heading_deg)
        return sp

    async def stop_and_hold(self, alt: float, yaw_deg: float | None = None) -> float:
        """Velocity 0 for STOP_S, then a position hold at the estimate's north/east, `alt` m
        up, for HOLD_S, heading `yaw_deg` (None: the current heading); the vehicle time at
        the start of the stop."""
        yaw = flows.heading(self.yaw_deg()) if yaw_deg is None else yaw_deg
        await self.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, yaw))
        t = self.now()
        await self.fly_for(flows.STOP_S)
        n, e, _ = self.ned()
        await self.offboard.set_position_ned(PositionNedYaw(n, e, -alt, yaw))
        self.log(f"hold at {flows.fmt((n, e, -alt))}")
        await self.fly_for(flows.HOLD_S)
        return t

    async def land(self) -> None:
        """offboard.stop() (Hold), action.land(), wait until landed and disarmed."""
        await self.offboard.stop()
        self.log("offboard stopped")
        await self.action.land()
        self.log("landing")
        await classic_link.wait_until("in_air() true, then false",
                                      lambda: self.tel.seen_in_air and self.tel.in_air is False,
                                      self.timeout)
        await classic_link.wait_until("disarmed", lambda: self.tel.armed is False, self.timeout)
        self.flying = False
        self.log("landed and disarmed")

    async def finish(self, flow: str, plan: dict, land: bool) -> dict:
        """Land if asked, then the flow's figures on the estimate and (with a truth log) on
        the truth, printed; returns {"flow", "plan", "estimate", "truth", "misses", "texts"
        (the STATUSTEXTs since the last flow)}."""
        if land:
            await self.land()
        if self.truth is not None:
            t = plan["t_end"]
            await classic_link.wait_until(f"the truth log up to {t:.2f} s",
                                          lambda: self.truth.covers(t),
                                          min(self.timeout, flows.TRUTH_WAIT_S), period=0.2)
        texts, self._texts_reported = self.texts[self._texts_reported:], len(self.texts)
        return flows.result(flow, plan, self.estimate, self.truth, self.log, texts)


# --- the flows --------------------------------------------------------------------------------

async def fly_position(f: Flight, alt: float = 5.0, side: float = 5.0,
                       hold_s: float = flows.POSITION_HOLD_S, land: bool = True) -> dict:
    """MAVSDK's offboard_position_ned at the Mambo's scale: the corners of a `side` square
    `alt` m up, a set_position_ned each `hold_s` s. Figure: the error at each hold's end."""
    await f.start(alt)
    holds = []
    for n, e in flows.square(side):
        sp = (n, e, -alt)
        await f.offboard.set_position_ned(PositionNedYaw(n, e, -alt, f.heading_deg))
        t0 = f.now()
        f.log(f"setpoint {flows.fmt(sp)}")
        t1 = await f.fly_for(hold_s)
        holds.append({"setpoint": sp, "t0": t0, "t1": t1})
    return await f.finish("position", {"holds": holds, "t_end": t1}, land)


async def fly_velocity(f: Flight, alt: float = 5.0, legs=flows.VELOCITY_LEGS,
                       land: bool = True) -> dict:
    """MAVSDK's offboard_velocity_ned: set_velocity_ned for each (velocity NED, seconds) of
    `legs`, then stop. Figure: the velocity error on each leg after 1 s."""
    await f.start(alt)
    done = []
    for velocity, seconds in legs:
        await f.offboard.set_velocity_ned(VelocityNedYaw(*velocity, f.heading_deg))
        t0 = f.now()
        f.log(f"velocity {flows.fmt(velocity)} m/s for {seconds} s")
        t1 = await f.fly_for(seconds)
        done.append({"velocity": tuple(velocity), "t0": t0, "t1": t1})
    await f.stop_and_hold(alt, f.heading_deg)
    return await f.finish("velocity", {"legs": done, "t_end": t1}, land)


async def fly_velocity_body(f: Flight, alt: float = 5.0, forward_m_s: float = 1.0,
                            yawspeed_deg_s: float = 20.0, seconds: float = 8.0,
                            land: bool = True) -> dict:
    """MAVSDK's offboard_velocity_body: set_velocity_body(forward, 0, 0, yawspeed) for
    `seconds`, then stop. Figure: speed along the path and yaw rate against the command."""
    await f.start(alt)
    await f.offboard.set_velocity_body(
        VelocityBodyYawspeed(forward_m_s, 0.0, 0.0, yawspeed_deg_s))
    t0 = f.now()
    f.log(f"body velocity {forward_m_s} m/s forward, yaw rate {yawspeed_deg_s} deg/s "
          f"for {seconds} s")
    t1 = await f.fly_for(seconds)
    await f.stop_and_hold(alt)
    leg = {"forward_m_s": forward_m_s, "right_m_s": 0.0, "down_m_s": 0.0,
           "yawspeed_deg_s": yawspeed_deg_s, "t0": t0, "t1": t1}
    return await f.finish("velocity_body", {"leg": leg, "t_end": t1}, land)


async def fly_position_velocity(f: Flight, alt: float = 5.0, length_m: float = 5.0,
                                speed_m_s: float = 1.0, bearing_deg: float = 0.0,
                                land: bool = True) -> dict:
    """MAVSDK's offboard_position_velocity_ned: set_position_velocity_ned along a straight
    line of `length_m` at `speed_m_s` (bearing from north), the position moving along it on
    the vehicle's clock, the velocity as feed-forward; then the end point with velocity 0.
    Figure: along- and cross-track error and velocity error after 1 s."""
    n0, e0, d0 = await f.start(alt)
    un, ue = math.cos(math.radians(bearing_deg)), math.sin(math.radians(bearing_deg))
    duration = length_m / speed_m_s
    yaw = f.heading_deg
    vel = VelocityNedYaw(un * speed_m_s, ue * speed_m_s, 0.0, yaw)
    f.log(f"line of {length_m} m at {speed_m_s} m/s, bearing {bearing_deg} deg")
    t0 = f.now()

    async def along() -> bool:
        s = speed_m_s * min(f.now() - t0, duration)
        await f.offboard.set_position_velocity_ned(
            PositionNedYaw(n0 + un * s, e0 + ue * s, d0, yaw), vel)
        return s < length_m
    t1 = await f.fly_while("the end of the line", along)
    end = (n0 + un * length_m, e0 + ue * length_m, d0)
    await f.offboard.set_position_velocity_ned(PositionNedYaw(*end, yaw),
                                               VelocityNedYaw(0.0, 0.0, 0.0, yaw))
    f.log(f"hold at {flows.fmt(end)}")
    await f.fly_for(flows.HOLD_S)
    line = {"start": (n0, e0, d0), "direction": (un, ue), "speed_m_s": speed_m_s,
            "length_m": length_m, "t0": t0, "t1": t1}
    return await f.finish("position_velocity", {"line": line, "t_end": t1}, land)


async def fly_attitude(f: Flight, alt: float = 5.0, steps=flows.ATTITUDE_STEPS,
                       step_s: float = flows.ATTITUDE_STEP_S, land: bool = True) -> dict:
    """MAVSDK's offboard_attitude at the Mambo's scale: from a hover, set_attitude for each
    (roll, pitch) of `steps` (deg, at the heading held), `step_s` s each, at the thrust that
    holds the height; then velocity 0 and a position hold. Figure: roll and pitch error
    after 0.5 s of each step."""
    await f.start(alt)
    done = []
    for roll, pitch in steps:
        thrust = flows.attitude_thrust(roll, pitch)
        await f.offboard.set_attitude(Attitude(roll, pitch, f.heading_deg, thrust))
        t0 = f.now()
        f.log(f"attitude roll {roll:+} pitch {pitch:+} deg, thrust {thrust:.3f}")
        t1 = await f.fly_for(step_s)
        done.append({"roll_deg": roll, "pitch_deg": pitch, "yaw_deg": f.heading_deg,
                     "thrust": thrust, "t0": t0, "t1": t1})
    await f.stop_and_hold(alt, f.heading_deg)
    return await f.finish("attitude", {"steps": done, "t_end": t1}, land)


FLY = {"position": fly_position, "velocity": fly_velocity, "velocity_body": fly_velocity_body,
       "position_velocity": fly_position_velocity, "attitude": fly_attitude}


async def fly_flows(drone, which=flows.FLOWS, one_flight: bool = False,
                    sim_log: str | None = None, alt: float = 5.0, side: float = 5.0,
                    timeout: float = 300.0, log=print) -> dict:
    """Fly the flows `which` (names of offboard_flows.FLOWS) in order, each its own flight
    or all in one (`one_flight`). Returns {flow: its result (Flight.finish)}."""
    out = {}
    async with Flight(drone, sim_log, timeout, log) as f:
        for i, name in enumerate(which):
            log(f"--- {name}")
            land = not one_flight or i == len(which) - 1
            kwargs = {"side": side} if name == "position" else {}
            out[name] = await FLY[name](f, alt=alt, land=land, **kwargs)
    return out


async def fly(drone, alt: float = 5.0, side: float = 5.0,
              hold_s: float = flows.POSITION_HOLD_S, timeout: float = 300.0,
              log=print) -> dict:
    """The first two examples in one flight: the position square, then 1 m/s east for 4 s,
    stop, land. Returns `corners` [(setpoint n, e, d), estimate error m at the end of the
    hold], `velocity_leg` the mean estimated (n, e) velocity after 1 s of the leg, `landed`,
    and the two flows' results (`position`, `velocity`)."""
    async with Flight(drone, None, timeout, log) as f:
        pos = await fly_position(f, alt, side, hold_s, land=False)
        vel = await fly_velocity(f, alt, legs=(((0.0, 1.0, 0.0), 4.0),), land=True)
        return {"corners": [(h["setpoint"], h["error_m"]) for h in pos["estimate"]["holds"]],
                "velocity_leg": vel["estimate"]["legs"][0]["mean"][:2],
                "landed": not f.flying, "seen_in_air": f.seen_in_air,
                "position": pos, "velocity": vel}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    flows.add_arguments(ap)

    async def flight(drone, args) -> None:
        out = await fly_flows(drone, flows.selected(args.flow), args.one_flight, args.sim_log,
                              args.alt, args.side, args.timeout)
        flows.summary(out, print)
        if args.json:
            print(json.dumps(out))
    return classic_link.run_main("offboard_classic", ap, flight, argv)


if __name__ == "__main__":
    raise SystemExit(main())
