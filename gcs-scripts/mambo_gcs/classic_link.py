"""The classic asyncio MAVSDK-Python API (`System()`): connection, telemetry and waiting
helpers shared by fly_orbit_classic.py, fly_square_classic.py and the tests.

That API is the gRPC MAVSDK-Python which `pip install mavsdk` gave up to 3.x; mavsdk 4 is
the native binding, with another API (`mambo_gcs.mavsdk_link`). It lives on as pip
`mavsdk-grpc` (4.0.5 here), which installs as the package `mavsdk_grpc`, so it sits beside
mavsdk 4.1 in one environment: `from mavsdk_grpc import System` (or
`import mavsdk_grpc as mavsdk`) instead of `from mavsdk import System`.

`System` is a gRPC client of mavsdk_server, a binary in the wheel
(mavsdk_grpc/bin/mavsdk_server). `System().connect(system_address=url)` starts it as
`mavsdk_server -p 50051 --sysid 245 --compid 190 URL`; mavsdk_server discovers the
autopilot on URL first and only then serves gRPC (on 0.0.0.0). Port 50051 is fixed, and
mavsdk_server binds it with SO_REUSEPORT: a second script started meanwhile binds the same
port without an error and the two servers share the calls. So `connect()` below starts the
same binary with `-p 0` (a port the system picks, read from its log) and hands that port to
`System(mavsdk_server_address="127.0.0.1", port=...)`, or attaches to a mavsdk_server that
is already running (`server="HOST:PORT"`).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib.resources
import inspect
import logging
import math
import re
import sys
import time
from typing import Any, AsyncIterator, Callable

from mavsdk_grpc import System

from mambo_gcs.mavsdk_link import DEFAULT_URL, FlightError

__all__ = ["DEFAULT_URL", "FlightError", "Telemetry", "bounded", "connect", "run_main",
           "server_binary", "start_server", "wait_until", "watching"]

SERVER_LOG = logging.getLogger("mavsdk_server")
_LISTEN = re.compile(r"Server set to listen on \S+:(\d+)")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LEVELS = {"Error": logging.ERROR, "Warn": logging.WARNING, "Info": logging.INFO,
           "Debug": logging.DEBUG}


def server_binary() -> str:
    """Path of the mavsdk_server binary that ships in the mavsdk-grpc wheel."""
    return str(importlib.resources.files("mavsdk_grpc.bin") / "mavsdk_server")


def _log_line(raw: bytes) -> str:
    """Forward one line of mavsdk_server's output to the "mavsdk_server" logger."""
    line = _ANSI.sub("", raw.decode("utf-8", errors="replace")).strip()
    level = logging.DEBUG
    m = re.match(r"\[[^|\]]*\|(\w+)\s*\]\s*(.*)", line)
    if m:
        level = _LEVELS.get(m.group(1), logging.DEBUG)
        line = m.group(2)
    if line:
        SERVER_LOG.log(level, line)
    return line


class _Server:
    """A mavsdk_server this process started, its gRPC port and the task reading its log."""

    def __init__(self, proc: asyncio.subprocess.Process, port: int):
        self.proc = proc
        self.port = port
        self._drain = asyncio.create_task(self._forward())

    async def _forward(self) -> None:
        while line := await self.proc.stdout.readline():
            _log_line(line)

    async def stop(self) -> None:
        """Terminate mavsdk_server and wait for it (kill after 5 s)."""
        await _end(self.proc)
        self._drain.cancel()
        await asyncio.gather(self._drain, return_exceptions=True)


async def _end(proc: asyncio.subprocess.Process) -> None:
    if proc.returncode is None:
        proc.terminate()
        try:
            await asyncio.wait_for(proc.wait(), 5.0)
        except asyncio.TimeoutError:
            proc.kill()
            await proc.wait()


async def start_server(url: str, timeout: float) -> _Server:
    """Start the bundled mavsdk_server on `url` with a gRPC port the system picks; return
    once it serves gRPC, that is once it has discovered an autopilot on `url`."""
    proc = await asyncio.create_subprocess_exec(
        server_binary(), "-p", "0", "--sysid", "245", "--compid", "190", url,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT)
    seen: list[str] = []

    async def listen_port() -> int | None:
        while raw := await proc.stdout.readline():
            seen.append(_log_line(raw))
            if m := _LISTEN.search(seen[-1]):
                return int(m.group(1))
        return None

    try:
        port = await asyncio.wait_for(listen_port(), timeout)
    except asyncio.TimeoutError:
        await _end(proc)
        raise FlightError(f"no autopilot on {url} within {timeout} s") from None
    if port is None:
        await _end(proc)
        raise FlightError(f"mavsdk_server exited {proc.returncode}: " + " | ".join(seen[-5:]))
    return _Server(proc, port)


async def bounded(what: str, aw, timeout: float):
    """Await `aw`; FlightError naming `what` after `timeout` s."""
    try:
        return await asyncio.wait_for(aw, timeout)
    except asyncio.TimeoutError:
        raise FlightError(f"timed out after {timeout} s waiting for {what}") from None


async def _until_connected(drone: System) -> None:
    async for state in drone.core.connection_state():
        if state.is_connected:
            return


@contextlib.asynccontextmanager
async def connect(url: str = DEFAULT_URL, timeout: float = 15.0,
                  server: str | None = None) -> AsyncIterator[System]:
    """A `System` connected to the autopilot on `url`, for an `async with` block.

    Without `server`, the bundled mavsdk_server is started on a free gRPC port and stopped
    at the end of the block; with `server="HOST:PORT"`, that running mavsdk_server (which
    was given its own connection URL) is used.
    """
    started = None
    try:
        if server is None:
            started = await start_server(url, timeout)
            host, port = "127.0.0.1", started.port
        else:
            host, _, port_text = server.rpartition(":")
            host, port = host or "127.0.0.1", int(port_text)
        drone = System(mavsdk_server_address=host, port=port)
        await bounded(f"mavsdk_server on {host}:{port}", drone.connect(), timeout)
        await bounded(f"an autopilot on {url}", _until_connected(drone), timeout)
        yield drone
    finally:
        if started is not None:
            await started.stop()


class Telemetry:
    """The latest of what `watching` follows (None until the first value)."""

    def __init__(self):
        self.position = None
        self.in_air: bool | None = None
        self.seen_in_air = False
        self.armed: bool | None = None
        self.flight_mode = None
        self.progress = None
        self.track: list[tuple[int, float, float, float]] = []

    def has_position(self) -> bool:
        """True once a finite position estimate has come."""
        return self.position is not None and math.isfinite(self.position.latitude_deg)

    def current_item(self) -> int:
        """The mission item in progress (0 before any progress report)."""
        return self.progress.current if self.progress is not None else 0


@contextlib.asynccontextmanager
async def watching(drone: System,
                   mission_progress: Callable[[], Any] | None = None
                   ) -> AsyncIterator[Telemetry]:
    """Follow position, in_air, armed, flight mode and (if given, e.g.
    `drone.mission_raw.mission_progress`) the mission progress with one `async for` task
    each, for the duration of the block. Every finite position is added to `track` as
    (current item, latitude, longitude, relative altitude)."""
    t = Telemetry()

    async def position():
        async for p in drone.telemetry.position():
            t.position = p
            if math.isfinite(p.relative_altitude_m):
                t.track.append((t.current_item(), p.latitude_deg, p.longitude_deg,
                                p.relative_altitude_m))

    async def in_air():
        async for flying in drone.telemetry.in_air():
            t.in_air = flying
            t.seen_in_air |= flying

    async def armed():
        async for a in drone.telemetry.armed():
            t.armed = a

    async def flight_mode():
        async for mode in drone.telemetry.flight_mode():
            t.flight_mode = mode

    async def progress():
        async for p in mission_progress():
            t.progress = p

    followers = [position, in_air, armed, flight_mode]
    if mission_progress is not None:
        followers.append(progress)
    tasks = [asyncio.create_task(f()) for f in followers]
    try:
        yield t
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)


async def wait_until(what: str, predicate: Callable[[], Any], timeout: float,
                     period: float = 0.05, progress: Callable[[], None] | None = None,
                     progress_every: float = 1.0) -> float:
    """Poll `predicate` (plain or async) until true; seconds waited. Raises FlightError
    after `timeout` s."""
    t0 = time.monotonic()
    last = t0
    while True:
        ok = predicate()
        if inspect.isawaitable(ok):
            ok = await ok
        if ok:
            return time.monotonic() - t0
        now = time.monotonic()
        if now - t0 > timeout:
            raise FlightError(f"timed out after {timeout} s waiting for {what}")
        if progress and now - last >= progress_every:
            progress()
            last = now
        await asyncio.sleep(period)


def run_main(name: str, ap: argparse.ArgumentParser, flight: Callable[[System, Any], Any],
             argv: list[str] | None = None) -> int:
    """The command line of a classic-API flight script: `ap` (which has the flight's own
    options, --timeout included) gains --connect, --mavsdk-server and --verbose, then
    `await flight(drone, args)` runs with a connected System. Exit status 0, or 1 with the
    error on stderr."""
    ap.add_argument("--connect", default=DEFAULT_URL, help="autopilot URL (default %(default)s)")
    ap.add_argument("--mavsdk-server", default=None, metavar="HOST:PORT",
                    help="use this running mavsdk_server instead of starting one")
    ap.add_argument("--verbose", action="store_true", help="keep mavsdk_server's log lines")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(name)s [%(levelname)s] %(message)s")

    async def run() -> None:
        async with connect(args.connect, min(args.timeout, 30.0),
                           server=args.mavsdk_server) as drone:
            await flight(drone, args)

    try:
        asyncio.run(run())
    except Exception as e:  # MissionError, MissionRawError, ActionError, FlightError
        print(f"{name}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0
