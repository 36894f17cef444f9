"""Connecting to the autopilot with pymavlink, shared by the pymavlink scripts and tests.

`connect()` returns pymavlink's own connection object once the autopilot's heartbeat is
seen, so a plain call keeps working (`master = connect(url)`, then `master.close()`), and
the object is a context manager that closes the connection at the end of the block:

    with connect("udpin:127.0.0.1:14550") as master:
        ...
"""

from __future__ import annotations

import time

from pymavlink import mavutil

mavlink = mavutil.mavlink


class LinkError(Exception):
    """No autopilot answered on the link in time."""


def connect(url: str, timeout: float = 10.0, source_system: int = 255):
    """Open `url` and wait for the autopilot's heartbeat (component 1); close on failure.

    The result has target_system / target_component set to the autopilot (system, 1).
    """
    master = mavutil.mavlink_connection(url, source_system=source_system, source_component=190)
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            master.close()
            raise LinkError(f"no HEARTBEAT on {url} within {timeout} s")
        hb = master.recv_match(type="HEARTBEAT", blocking=True, timeout=min(left, 1.0))
        if hb is not None and hb.get_srcComponent() == 1 and hb.type != mavlink.MAV_TYPE_GCS:
            master.target_system = hb.get_srcSystem()
            master.target_component = 1
            return master


def recv_from_target(master, types, deadline: float, wait: float):
    """Next message of `types` from the target system, waiting at most `wait` s (and never
    past the monotonic `deadline`); None if none came."""
    end = min(deadline, time.monotonic() + wait)
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return None
        m = master.recv_match(type=types, blocking=True, timeout=left)
        if m is not None and m.get_srcSystem() == master.target_system:
            return m
