#!/usr/bin/env python3
"""Manual control with the classic asyncio MAVSDK-Python API (`System()`): MAVSDK-Python's
manual_control example, made deterministic, flown on the Mambo in Position mode.

Usage:
    python gcs-scripts/manual_control_classic.py [--connect udpin://127.0.0.1:14540]
                                                 [--rate 20] [--centred 10] [--forward 5]
                                                 [--release 6] [--timeout 120]
                                                 [--mavsdk-server HOST:PORT]

The same flight as manual_control.py (MAVSDK 4.1's native binding): a background task sends
drone.manual_control.set_manual_control_input at --rate Hz of wall time for the whole
session (centred: x 0, y 0, z 0.5, r 0), then arm, action.takeoff(), in the air at
MIS_TAKEOFF_ALT, manual_control.start_position_control() (DO_SET_MODE 1, 3, 0: POSCTL),
--centred s centred, --forward s full forward (x = 1), --release s centred; then the stream
stops and the autopilot's manual-control loss (COM_RC_LOSS_T 0.5 s, NAV_RCL_ACT Return)
brings it home and lands it. Phases are vehicle time (the attitude_euler timestamp); at
`sitl up --speed N` give --rate 20*N to keep 20 Hz of vehicle time (the loss timeout is
vehicle time).

It prints the figures of the vehicle's estimate (telemetry position_velocity_ned) and the
loss timing, and returns them with the phase times (vehicle µs); the truth of the same
phases is `mambo_gcs.truth.manual_control_figures(Truth(FILE), out["phases"],
out["speed_limit_m_s"])` once `sitl up --sim-log FILE` has stopped.

Functions (fly) are importable; fly is a coroutine.
"""

from __future__ import annotations

import argparse
import asyncio
import time

from mavsdk_grpc.action import ActionError
from mavsdk_grpc.telemetry import FlightMode

from mambo_gcs import classic_link
from mambo_gcs.truth import Truth, manual_control_figures, manual_control_report

CENTRED = (0.0, 0.0, 0.5, 0.0)
FORWARD = (1.0, 0.0, 0.5, 0.0)
LOST_TEXT = "manual control lost for"
MAX_SESSION_S = 900.0
DEFAULT_SPEED_M_S = 2.0
ACCEL_M_S2 = 1.0


class Vehicle:
    """What the flight follows besides classic_link.watching: the vehicle's clock
    (attitude_euler timestamp, µs), the latest position_velocity_ned, every STATUSTEXT and
    every flight mode with the vehicle time it arrived at; and the stick stream."""

    def __init__(self, drone, rate_hz: float):
        self.drone = drone
        self.us = 0
        self.pv = None
        self.texts: list[tuple[int, str]] = []
        self.modes: list[tuple[int, FlightMode]] = []
        self.sticks = CENTRED
        self.period = 1.0 / rate_hz
        self.max_count = int(rate_hz * MAX_SESSION_S)
        self.sent = 0
        self.last_wall: float | None = None
        self.last_us: int | None = None
        self.max_gap_s = 0.0
        self._followers: list[asyncio.Task] = []
        self._stream: asyncio.Task | None = None

    async def _clock(self):
        async for a in self.drone.telemetry.attitude_euler():
            self.us = max(self.us, int(a.timestamp_us))

    async def _pv(self):
        async for pv in self.drone.telemetry.position_velocity_ned():
            self.pv = pv

    async def _texts(self):
        async for t in self.drone.telemetry.status_text():
            self.texts.append((self.us, t.text))

    async def _modes(self):
        async for m in self.drone.telemetry.flight_mode():
            if not self.modes or self.modes[-1][1] != m:
                self.modes.append((self.us, m))

    async def _send(self):
        mc = self.drone.manual_control
        next_t = time.monotonic()
        while self.sent < self.max_count:
            x, y, z, r = self.sticks
            await mc.set_manual_control_input(x, y, z, r)
            now = time.monotonic()
            if self.last_wall is not None:
                self.max_gap_s = max(self.max_gap_s, now - self.last_wall)
            self.last_wall, self.last_us = now, self.us
            self.sent += 1
            next_t = max(next_t + self.period, now)
            await asyncio.sleep(max(next_t - time.monotonic(), 0.0))

    def follow(self) -> None:
        self._followers = [asyncio.create_task(f()) for f in
                           (self._clock, self._pv, self._texts, self._modes)]

    def start_stream(self) -> None:
        self._stream = asyncio.create_task(self._send())

    def check_stream(self) -> None:
        if self._stream is not None and self._stream.done():
            err = None if self._stream.cancelled() else self._stream.exception()
            raise classic_link.FlightError(
                f"manual control stream ended after {self.sent}: {err!r}")

    async def stop_stream(self) -> None:
        if self._stream is not None and not self._stream.done():
            self._stream.cancel()
            await asyncio.gather(self._stream, return_exceptions=True)

    async def close(self) -> None:
        await self.stop_stream()
        for t in self._followers:
            t.cancel()
        await asyncio.gather(*self._followers, return_exceptions=True)

    def sample(self, track: list) -> None:
        """Append the estimate (t s, n, e, height, vn, ve, vup) if the clock moved on."""
        if self.pv is None or (track and self.us <= track[-1][0] * 1e6):
            return
        p, v = self.pv.position, self.pv.velocity
        track.append((self.us * 1e-6, p.north_m, p.east_m, -p.down_m,
                      v.north_m_s, v.east_m_s, -v.down_m_s))

    def text_at(self, prefix: str):
        return next(((us, t) for us, t in self.texts if t.startswith(prefix)), None)

    def mode_since(self, us: int, pred):
        return next(((t, m) for t, m in self.modes if t >= us and pred(m)), None)


async def _phase(seconds: float, v: Vehicle, track: list, timeout: float) -> tuple[int, int]:
    """Let `seconds` of vehicle time pass while sampling the estimate; (start, end) µs."""
    t0 = v.us
    end = t0 + int(seconds * 1e6)

    def done() -> bool:
        v.check_stream()
        v.sample(track)
        return v.us >= end

    await classic_link.wait_until(f"{seconds} s of vehicle time", done, timeout, period=0.02)
    return t0, v.us


async def _arm(drone, log, timeout: float) -> None:
    """Arm; while the estimate is not valid yet (TEMPORARILY_REJECTED) again every 0.5 s."""
    tries = []

    async def armed() -> bool:
        try:
            await drone.action.arm()
        except ActionError as e:
            tries.append(str(e))
            return False
        return True

    try:
        await classic_link.wait_until("arming accepted", armed, timeout, period=0.5)
    finally:
        if tries:
            log(f"arm refused {len(tries)} time(s) first: {tries[-1]}")


async def fly(drone, rate_hz: float = 20.0, centred_s: float = 10.0, forward_s: float = 5.0,
              release_s: float = 6.0, timeout: float = 120.0, log=print) -> dict:
    """Stream centred sticks, arm, take off, Position mode, hold, full forward, release,
    stop the stream and wait for the loss action (Return) to land. Returns the figures of
    the estimate, the phase times (vehicle µs) and the loss timing."""
    out: dict = {"phases": {}, "api": "classic"}
    v = Vehicle(drone, rate_hz)
    track: list = []
    async with classic_link.watching(drone) as tel:
        v.follow()
        try:
            await classic_link.wait_until("a position estimate", tel.has_position, 30)
            try:
                speed_limit = await drone.param.get_param_float("MPC_VEL_MANUAL")
            except Exception as e:  # noqa: BLE001 - the documented default then
                log(f"MPC_VEL_MANUAL not read ({e}); using {DEFAULT_SPEED_M_S}")
                speed_limit = DEFAULT_SPEED_M_S
            takeoff_alt = await drone.param.get_param_float("MIS_TAKEOFF_ALT")
            out["speed_limit_m_s"], out["takeoff_alt_m"] = speed_limit, takeoff_alt
            await classic_link.wait_until("the vehicle's clock", lambda: v.us > 0, 10)
            v.start_stream()
            await classic_link.wait_until("the first sticks sent", lambda: v.sent > 0, 5)
            log(f"sending centred sticks at {rate_hz:g} Hz; MPC_VEL_MANUAL "
                f"{speed_limit:g} m/s")
            await _arm(drone, log, 30)
            log("armed")
            await drone.action.takeoff()

            def hovering() -> bool:
                v.check_stream()
                return (tel.in_air is True and tel.flight_mode == FlightMode.HOLD
                        and abs(tel.position.relative_altitude_m - takeoff_alt) < 0.1)

            await classic_link.wait_until(f"in the air, holding at {takeoff_alt:g} m",
                                          hovering, timeout)
            log(f"holding at {tel.position.relative_altitude_m:.2f} m")
            await drone.manual_control.start_position_control()
            await classic_link.wait_until("Position mode (POSCTL)",
                                          lambda: tel.flight_mode == FlightMode.POSCTL, 10)
            log("position control started")

            out["phases"]["centred"] = await _phase(centred_s, v, track, timeout)
            v.sticks = FORWARD
            out["phases"]["forward"] = await _phase(forward_s, v, track, timeout)
            v.sticks = CENTRED
            out["phases"]["released"] = await _phase(release_s, v, track, timeout)
            if tel.flight_mode != FlightMode.POSCTL:
                raise classic_link.FlightError(f"left Position mode: {v.modes}; "
                                               f"texts {v.texts}")
            v.check_stream()
            await v.stop_stream()
            out["sent"], out["max_gap_s"] = v.sent, v.max_gap_s
            stopped_us, stopped_wall = v.last_us, v.last_wall
            log(f"stream stopped after {v.sent} inputs (largest gap {v.max_gap_s:.3f} s)")

            await classic_link.wait_until(
                "the manual-control loss and a mode change",
                lambda: v.text_at(LOST_TEXT) is not None
                and tel.flight_mode != FlightMode.POSCTL, 30, period=0.01)
            wall_s = time.monotonic() - stopped_wall
            lost = v.text_at(LOST_TEXT)
            mode = v.mode_since(stopped_us, lambda m: m != FlightMode.POSCTL)
            out["loss"] = {
                "text": lost[1],
                "text_after_s": (lost[0] - stopped_us) * 1e-6,
                "mode": mode[1].name if mode else str(tel.flight_mode),
                "mode_after_s": (mode[0] - stopped_us) * 1e-6 if mode else float("nan"),
                "wall_s": wall_s,
            }
            log(f"{lost[1]!r}; mode {out['loss']['mode']}")
            await classic_link.wait_until("landed and disarmed after the Return",
                                          lambda: tel.in_air is False and tel.armed is False,
                                          timeout)
            out["landed"] = True
            out["modes"] = [m.name for _, m in v.modes]
            out["texts"] = [t for _, t in v.texts]
            p = v.pv.position
            out["final_estimate_ned"] = (p.north_m, p.east_m, p.down_m)
            log(f"landed and disarmed at n {p.north_m:.2f} e {p.east_m:.2f} (estimate)")
        finally:
            await v.close()
    out["estimate"] = manual_control_figures(Truth.from_samples(track), out["phases"],
                                             speed_limit, ACCEL_M_S2, min_rows=10)
    for line in manual_control_report(out, "estimate"):
        log(line)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rate", type=float, default=20.0,
                    help="manual control inputs a second, wall time (default %(default)s)")
    ap.add_argument("--centred", type=float, default=10.0, help="centred hold, vehicle s")
    ap.add_argument("--forward", type=float, default=5.0, help="full forward, vehicle s")
    ap.add_argument("--release", type=float, default=6.0, help="centred after, vehicle s")
    ap.add_argument("--timeout", type=float, default=120.0, help="wall seconds per wait")
    return classic_link.run_main(
        "manual_control_classic", ap,
        lambda drone, args: fly(drone, args.rate, args.centred, args.forward, args.release,
                                timeout=args.timeout), argv)


if __name__ == "__main__":
    raise SystemExit(main())
