"""MAVSDK 4.1.0 (native binding) connection and waiting helpers shared by fly_orbit.py,
fly_square.py and the tests. (The classic asyncio `System()` API is `mambo_gcs.classic_link`.)

MAVSDK 4 is not the old gRPC MAVSDK-Python: `System()` cannot be built directly; the
ground station is `Mavsdk(Configuration.create_with_component_type(GROUND_STATION))` and
the vehicle comes from `first_autopilot(timeout)`. The autopilot's API link sends to
127.0.0.1:(14540 + instance), so the URL is `udpin://127.0.0.1:14540` for instance 0.
"""

from __future__ import annotations

import asyncio
import sys
import time
from typing import Awaitable, Callable

from mavsdk import ComponentType, Configuration, ConnectionResult, LogLevel, Mavsdk
from mavsdk import log_subscribe

DEFAULT_URL = "udpin://127.0.0.1:14540"


class FlightError(Exception):
    """A step of a flight did not happen in time."""


def quiet_mavsdk_logs(min_level: LogLevel = LogLevel.WARN) -> None:
    """Drop MAVSDK's own log lines below `min_level` (it prints DEBUG/INFO by default)."""
    def handler(level, message, file, line):
        if level >= min_level:
            print(f"mavsdk [{level.name}] {message}", file=sys.stderr)
        return True
    log_subscribe(handler)


class Connection:
    """A Mavsdk instance and the autopilot it found.

    `with connect(url) as system:` destroys the Mavsdk at the end of the block;
    `mavsdk, system = connect(url)` (then `mavsdk.destroy()`) works as well.
    """

    def __init__(self, mavsdk: Mavsdk, system):
        self.mavsdk = mavsdk
        self.system = system

    def __iter__(self):
        return iter((self.mavsdk, self.system))

    def __enter__(self):
        return self.system

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the Mavsdk instance (once)."""
        if self.mavsdk is not None:
            self.mavsdk.destroy()
            self.mavsdk = None


def connect(url: str = DEFAULT_URL, timeout: float = 15.0) -> Connection:
    """The Mavsdk instance and the first autopilot seen on `url` within `timeout` s."""
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    result = mavsdk.add_any_connection(url)
    if result != ConnectionResult.SUCCESS:
        mavsdk.destroy()
        raise FlightError(f"add_any_connection({url}) failed: {ConnectionResult(result).name}")
    system = mavsdk.first_autopilot(timeout)
    if system is None:
        mavsdk.destroy()
        raise FlightError(f"no autopilot on {url} within {timeout} s")
    return Connection(mavsdk, system)


def wait_for(what: str, predicate: Callable[[], bool], timeout: float,
             period: float = 0.05, progress: Callable[[], None] | None = None,
             progress_every: float = 1.0) -> float:
    """Poll `predicate` until true; seconds waited. Raises FlightError after `timeout`."""
    t0 = time.monotonic()
    last = t0
    while not predicate():
        now = time.monotonic()
        if now - t0 > timeout:
            raise FlightError(f"timed out after {timeout} s waiting for {what}")
        if progress and now - last >= progress_every:
            progress()
            last = now
        time.sleep(period)
    return time.monotonic() - t0


async def bounded(what: str, aw: Awaitable, timeout: float):
    """Await `aw` (the asyncio API's calls); FlightError naming `what` after `timeout` s."""
    try:
        return await asyncio.wait_for(aw, timeout)
    except asyncio.TimeoutError:
        raise FlightError(f"timed out after {timeout} s: {what}") from None


async def until(what: str, predicate: Callable[[], Awaitable[bool]], timeout: float,
                period: float = 0.05) -> None:
    """Await `predicate()` every `period` s until true; FlightError after `timeout` s."""
    t0 = time.monotonic()
    while not await predicate():
        if time.monotonic() - t0 > timeout:
            raise FlightError(f"timed out after {timeout} s waiting for {what}")
        await asyncio.sleep(period)


def watch_in_air_and_armed(tel, out: dict) -> list[asyncio.Task]:
    """Tasks that keep out["in_air"], out["seen_in_air"] and out["armed"] as the asyncio
    API's `tel` (TelemetryAsync) reports them; the caller cancels them."""
    out.setdefault("seen_in_air", False)
    out.setdefault("in_air", None)
    out.setdefault("armed", None)

    async def in_air():
        async for flying in tel.subscribe_in_air():
            out["in_air"] = flying
            out["seen_in_air"] |= flying

    async def armed():
        async for a in tel.subscribe_armed():
            out["armed"] = a

    return [asyncio.create_task(in_air()), asyncio.create_task(armed())]


async def fly_uploaded_mission(action, mission, out: dict, cap_s: float,
                               period: float = 0.05) -> None:
    """Arm, start the uploaded mission (MissionRawAsync) and wait, at most `cap_s` s, until
    it is finished and the vehicle has flown, landed and disarmed (`out` kept by
    watch_in_air_and_armed). Sets out["flight_wall_s"] (arm to disarmed) and
    out["finished"]."""
    t0 = time.monotonic()
    await bounded("arm", action.arm(), 10.0)
    await bounded("start_mission", mission.start_mission(), 10.0)

    async def landed_and_disarmed():
        return (out["seen_in_air"] and out["in_air"] is False and out["armed"] is False
                and await mission.is_mission_finished())

    await until("mission finished, landed and disarmed", landed_and_disarmed, cap_s, period)
    out["flight_wall_s"] = time.monotonic() - t0
    out["finished"] = await mission.is_mission_finished()
