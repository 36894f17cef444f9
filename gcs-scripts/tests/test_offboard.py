"""Offboard over MAVLink with pymavlink (docs/mavlink.md, "Offboard"), as PX4 SITL users
drive it: SET_POSITION_TARGET_LOCAL_NED streamed before and during the mode, DO_SET_MODE to
PX4's OFFBOARD (main mode 6).

  * switching to Offboard without a setpoint stream is DENIED, with a STATUSTEXT saying why;
  * with a stream (> 2 Hz for more than 1 s) it is ACCEPTED, the vehicle lifts off to the
    setpoint, and when the stream stops, COM_OBL_RC_ACT (Position = Hold without sticks)
    follows after COM_OF_LOSS_T (1 s), with PX4's kind of message.

At --speed 1 the 20 Hz (wall) stream is 20 Hz of vehicle time. Every wait is bounded in wall
time, every loop that sends is bounded in count; the loss is timed in the vehicle's own
clock (time_boot_ms of the STATUSTEXT and of the last setpoint's moment).
"""

from __future__ import annotations

import time

import pytest

from conftest import Sitl
from mambo_gcs.pymavlink_link import mavlink
from test_envelope import ACCEPTED, MODE_HOLD, Vehicle

SPEED = "1"
MODE_OFFBOARD = 6 << 16
DENIED = mavlink.MAV_RESULT_DENIED
# Position only (velocity, acceleration, yaw and yaw rate ignored), as MAVSDK's
# set_position_ned sends it but with the heading held.
POSITION_ONLY = 0b1101_1111_1000
# The stream: every 50 ms of wall time, at most this many setpoints in a test.
PERIOD_S = 0.05
MAX_SETPOINTS = 2000


class Streamer(Vehicle):
    """A Vehicle that streams `setpoint` (north, east, down, m; None = silent) while it polls,
    and keeps the latest POSITION_TARGET_LOCAL_NED (the reference flown)."""

    TYPES = Vehicle.TYPES + ["POSITION_TARGET_LOCAL_NED"]

    def __init__(self, mav):
        super().__init__(mav)
        self.target = None
        self.setpoint: tuple[float, float, float] | None = None
        self.sent = 0
        self.last_sent_ms: int | None = None
        self._next = 0.0

    def poll(self, wait: float) -> None:
        end = time.monotonic() + wait
        while True:
            now = time.monotonic()
            if self.setpoint is not None and now >= self._next:
                assert self.sent < MAX_SETPOINTS, "setpoint budget spent"
                n, e, d = self.setpoint
                self.mav.mav.set_position_target_local_ned_send(
                    self.time_ms or 0, self.ts, 1, mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
                    n, e, d, 0, 0, 0, 0, 0, 0, 0, 0)
                self.sent += 1
                self.last_sent_ms = self.time_ms
                self._next = now + PERIOD_S
            left = end - time.monotonic()
            if left <= 0:
                return
            super().poll(min(left, PERIOD_S / 2))

    def _take(self, m) -> None:
        if m.get_type() == "POSITION_TARGET_LOCAL_NED":
            self.target = m
        super()._take(m)

    def set_mode(self, main: int):
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                                 mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, 0)


@pytest.fixture
def vehicle(tmp_path):
    s = Sitl(tmp_path, SPEED)
    try:
        s.connect()
        v = Streamer(s.mav)
        v.set_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10.0)
        yield v
    finally:
        rc = s.stop()
    assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"


def test_offboard_without_a_setpoint_stream_is_denied_with_a_statustext(vehicle):
    v = vehicle
    v.arm()
    ack = v.set_mode(6)
    assert ack.result == DENIED, ack
    want = "Offboard refused: no setpoint stream"
    v.wait(repr(want), lambda: any(t == want for _, _, t in v.texts), 5.0)
    assert v.mode != MODE_OFFBOARD
    ack = v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack.result == ACCEPTED, ack


def test_a_stopped_setpoint_stream_holds_after_com_of_loss_t(vehicle):
    v = vehicle
    v.arm()
    v.setpoint = (0.0, 0.0, 0.0)
    v.hold_for(1.5, 10.0)
    ack = v.set_mode(6)
    assert ack.result == ACCEPTED, (ack, v.texts)
    v.wait("the OFFBOARD heartbeat", lambda: v.mode == MODE_OFFBOARD, 5.0)
    # 2 m up: the vehicle lifts off and flies to it.
    v.setpoint = (0.0, 0.0, -2.0)
    v.wait("2 m up", lambda: v.ned is not None and v.ned[2] > 1.9, 30.0)
    v.hold_for(3.0, 10.0)
    assert abs(v.ned[2] - 2.0) < 0.2 and abs(v.ned[0]) < 0.3 and abs(v.ned[1]) < 0.3, v.ned
    # The reference flown comes back (PX4's POSITION_TARGET_LOCAL_NED, LOCAL_NED).
    t = v.target
    assert t is not None and t.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED, t
    assert abs(t.z + 2.0) < 0.01 and abs(t.x) < 0.01 and abs(t.y) < 0.01, t
    # Bad setpoints between the good ones: each refused once with its reason, none flown.
    bad = [
        (mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY, (0.0, 0.0, -12.0),
         "Offboard refused: 12.0 m above the 10.0 m limit"),
        (mavlink.MAV_FRAME_GLOBAL_INT, POSITION_ONLY, (0.0, 0.0, -2.0),
         "Offboard setpoint: frame 5 unsupported"),
        # Acceleration as a force (bit 10), positions and velocities ignored.
        (mavlink.MAV_FRAME_LOCAL_NED, 0b1110_0011_1111, (0.0, 0.0, 0.0),
         "Offboard setpoint: force not supported"),
    ]
    for frame, mask, (n, e, d), want in bad:
        for _ in range(3):
            v.mav.mav.set_position_target_local_ned_send(
                v.time_ms or 0, v.ts, 1, frame, mask, n, e, d, 0, 0, 0, 1.0, 0, 0, 0, 0)
            v.poll(0.1)
        v.wait(repr(want), lambda want=want: any(t == want for _, _, t in v.texts), 5.0)
        assert sum(t == want for _, _, t in v.texts) == 1, v.texts
    v.hold_for(1.0, 5.0)
    assert v.mode == MODE_OFFBOARD
    assert abs(v.ned[2] - 2.0) < 0.2 and abs(v.ned[0]) < 0.3 and abs(v.ned[1]) < 0.3, v.ned
    v.setpoint = None
    stopped_ms = v.last_sent_ms
    v.wait("Hold after the loss", lambda: v.mode == MODE_HOLD, 10.0)
    lost = [(ms, sev, t) for ms, sev, t in v.texts if t.startswith("offboard setpoints lost")]
    assert lost, v.texts
    ms, sev, text = lost[0]
    assert sev == mavlink.MAV_SEVERITY_CRITICAL, lost
    assert text.endswith(": Hold"), text
    after_ms = ms - stopped_ms
    print(f"stream stopped at {stopped_ms} ms; {text!r} at {ms} ms ({after_ms} ms later)")
    # More than COM_OF_LOSS_T (1 s) after the last setpoint. Both moments are read off the
    # telemetry's time_boot_ms (10 Hz), each up to 0.1 s behind the vehicle: 0.9..1.6 s.
    assert 900 <= after_ms <= 1600, (stopped_ms, lost)
    # It holds there.
    v.hold_for(3.0, 10.0)
    assert abs(v.ned[2] - 2.0) < 0.2, v.ned
    ack = v.command_long(mavlink.MAV_CMD_NAV_LAND)
    assert ack.result == ACCEPTED, ack
    v.wait_disarmed(40.0)


# MAVSDK's offboard flows, in both APIs, are test_offboard_flows.py's (on truth).
