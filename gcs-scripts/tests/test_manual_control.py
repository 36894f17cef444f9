"""Manual control over MAVLink (MANUAL_CONTROL flown in Position mode, and the
manual-control loss failsafe COM_RC_LOSS_T / NAV_RCL_ACT), against the real binaries.
Altitude and Stabilized are not flown here.

  * MAVSDK's manual_control example flow, in MAVSDK 4.1 (manual_control.py) and in the
    classic asyncio API (manual_control_classic.py), judged on the simulator's truth
    (`sitl up --sim-log FILE`): centred sticks hold the point, full forward stick flies at
    MPC_VEL_MANUAL, released sticks brake to a stop, and when the stream stops the vehicle
    says so after COM_RC_LOSS_T (0.5 s), returns and lands;
  * pymavlink: Position mode and arming in it are refused without a live MANUAL_CONTROL
    stream, with PX4's kind of STATUSTEXT; with one the mode is entered (HEARTBEAT
    custom_mode 3 << 16), the throttle stick takes off from the ground, and a stream that
    stops in flight brings the loss message and the loss action (Return);
  * an ARM repeated within 3 s of an accepted ARM, with a DISARM in between, is judged
    again (the duplicate cache only replays a sender's last command).

Speed: $MANUAL_SPEED (default "2"). Stick streams run at 20 Hz of vehicle time, i.e.
20 x speed Hz of wall time, because the 0.5 s loss timeout is vehicle time. Every wait is
bounded in wall time and every loop that sends is bounded in count; the flights' phases
and the loss delay are counted in the vehicle's own time (time_boot_ms, MAVSDK's attitude
timestamp), the simulator's clock in lockstep.
"""

from __future__ import annotations

import asyncio
import os
import time

import pytest

from conftest import Sitl
from mambo_gcs.pymavlink_link import mavlink
from mambo_gcs.truth import Truth, manual_control_figures, manual_control_report
from test_envelope import ACCEPTED, Vehicle

SPEED = os.environ.get("MANUAL_SPEED", "2")
SPEED_X = 1.0 if SPEED == "max" else max(float(SPEED), 1.0)
# 20 Hz of vehicle time, in wall time (at least 20 Hz).
RATE_HZ = 20.0 * SPEED_X
MAX_INPUTS = int(RATE_HZ * 180)

DENIED = mavlink.MAV_RESULT_DENIED
MODE_POSITION = 3 << 16
MODE_RETURN = 0x05040000
CENTRED = (0, 0, 500, 0)
LOST = "manual control lost for"

# Bars (truth).
DRIFT_BAR_M = 0.3
PEAK_TOLERANCE = 0.05        # peak speed <= MPC_VEL_MANUAL * (1 + this)
MEAN_FRACTION = 0.8          # mean speed once it has sped up >= this * MPC_VEL_MANUAL
STOPPED_M_S = 0.1
LOSS_WINDOW_S = (0.45, 0.9)  # loss message this long after the last input, vehicle s
TOUCHDOWN_BAR_M = 0.5        # from home after the Return


# --- MAVSDK: the example flow in both APIs, judged on the truth -------------------------------

@pytest.mark.parametrize("api", ["v4", "classic"])
def test_mavsdk_manual_control_example_flow_on_the_truth(api, tmp_path):
    """Stream centred sticks, arm, takeoff(), start_position_control(); 10 s centred, 5 s
    full forward, 6 s released; stop the stream: the loss message after ~0.5 s, Return,
    landed. Truth bars: drift <= 0.3 m (horizontal and vertical) in the centred hold; peak
    speed <= MPC_VEL_MANUAL + 5 %, mean >= 80 % of it once sped up (after MPC_VEL_MANUAL /
    1 m/s² s: the whole 5 s including the ramp can average at most 80 %); below 0.1 m/s
    after the release and still at the end of it; touchdown within 0.5 m of home."""
    import manual_control
    import manual_control_classic
    from mambo_gcs import classic_link, mavsdk_link

    log_path = os.path.join(str(tmp_path), "truth.csv")
    s = Sitl(tmp_path, SPEED, extra_args=("--sim-log", log_path))
    lines: list[str] = []
    t0 = time.monotonic()
    try:
        s.connect()
        s.disconnect()
        mavsdk_link.quiet_mavsdk_logs()
        if api == "v4":
            with mavsdk_link.connect(s.api_url, 15) as system:
                out = manual_control.fly(system, RATE_HZ, timeout=90, log=lines.append)
        else:
            async def run():
                async with classic_link.connect(s.api_url, 15) as drone:
                    return await manual_control_classic.fly(drone, RATE_HZ, timeout=90,
                                                            log=lines.append)
            out = asyncio.run(run())
    finally:
        rc = s.stop()
    wall = time.monotonic() - t0
    assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"
    limit = out["speed_limit_m_s"]
    out["truth"] = manual_control_figures(Truth(log_path), out["phases"], limit)
    print(f"\n{api} at --speed {SPEED} ({RATE_HZ:g} Hz of sticks, {out['sent']} sent, "
          f"largest gap {out['max_gap_s']:.3f} s wall; flight {wall:.1f} s wall); "
          f"MPC_VEL_MANUAL {limit:g} m/s")
    for line in manual_control_report(out, "estimate") + manual_control_report(out, "truth"):
        print(f"{api}: {line}")
    f, lo = out["truth"], out["loss"]
    assert limit == pytest.approx(2.0), out
    assert f["centred_h_drift_m"] <= DRIFT_BAR_M and f["centred_v_drift_m"] <= DRIFT_BAR_M, f
    assert f["forward_peak_m_s"] <= limit * (1 + PEAK_TOLERANCE), f
    assert f["forward_cruise_mean_m_s"] >= MEAN_FRACTION * limit, f
    # Forward is along the heading (the vehicle faces north at take-off): within 10 deg.
    assert abs(f["forward_track_deg"]) <= 10.0, f
    assert f["brake_time_s"] < 6.0, f
    assert f["release_last_s_peak_m_s"] < STOPPED_M_S, f
    assert lo["text"].startswith(LOST) and lo["text"].endswith(": Return"), (lo, lines)
    assert lo["mode"] == "RETURN_TO_LAUNCH", (lo, out["modes"])
    assert LOSS_WINDOW_S[0] <= lo["text_after_s"] <= LOSS_WINDOW_S[1], lo
    assert LOSS_WINDOW_S[0] <= lo["mode_after_s"] <= LOSS_WINDOW_S[1], lo
    assert out["landed"] is True
    assert f["final_height_m"] < 0.05 and f["final_home_distance_m"] <= TOUCHDOWN_BAR_M, f


# --- pymavlink -------------------------------------------------------------------------------

class Sticks(Vehicle):
    """A Vehicle that sends MANUAL_CONTROL `sticks` (x, y, z, r as sent; None = silent) to
    `target` every 1/RATE_HZ s of wall time while it polls, at most MAX_INPUTS in all."""

    def __init__(self, mav, target: int):
        super().__init__(mav)
        self.target = target
        self.sticks: tuple[int, int, int, int] | None = None
        self.sent = 0
        self.last_sent_ms: int | None = None
        self._next = 0.0

    def poll(self, wait: float) -> None:
        period = 1.0 / RATE_HZ
        end = time.monotonic() + wait
        while True:
            now = time.monotonic()
            if self.sticks is not None and now >= self._next:
                assert self.sent < MAX_INPUTS, "MANUAL_CONTROL budget spent"
                self.mav.mav.manual_control_send(self.target, *self.sticks, 0)
                self.sent += 1
                self.last_sent_ms = self.time_ms
                self._next = max(self._next + period, now)
            left = end - time.monotonic()
            if left <= 0:
                return
            super().poll(min(left, period / 2))

    def set_mode(self, main: int):
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                                 mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, 0)

    def said(self, text: str) -> bool:
        return any(t == text for _, _, t in self.texts)


@pytest.fixture
def sticks_vehicle(tmp_path):
    """Factory: sticks_vehicle(target_of) -> a Sticks on a running sitl at SPEED, sending to
    target_of(sitl) (0 = broadcast, or the system id)."""
    started = []

    def make(target_of):
        s = Sitl(tmp_path, SPEED)
        started.append(s)
        s.connect()
        v = Sticks(s.mav, target_of(s))
        # Position and time more often than the GCS link's 5 Hz (wall), as a GCS may ask.
        v.set_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 25.0)
        return v

    yield make
    for s in started:
        rc = s.stop()
        assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"


# The autopilot replays its answer to an accepted command repeated by the same sender with
# the same parameters within 3 s of wall time (autopilot/src/link/gcs/service.rs,
# DUPLICATE_WINDOW_MS), even when other commands were accepted in between: an ARM within
# 3 s of an earlier accepted ARM, with a DISARM between, is answered ACCEPTED and neither
# arms nor is judged (test_rearming_within_3_s_is_judged_again below). Tests that arm twice
# wait this long of wall time between the two.
REPLAY_WINDOW_S = 3.5


def _arm_disarm_in_hold(v: Sticks) -> float:
    """Arm (retrying while the estimate is not valid yet) and disarm, in Hold; the wall
    time (monotonic) of the accepted ARM."""
    v.arm()
    armed_at = time.monotonic()
    ack = v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack.result == ACCEPTED, ack
    v.wait("disarmed", lambda: v.armed is False, 5.0)
    return armed_at


def _position_mode_then_silence(v: Sticks) -> int:
    """Stream centred sticks 1 s, DO_SET_MODE Position (ACCEPTED, HEARTBEAT 3 << 16), stop
    the stream for 1 s of vehicle time (> COM_RC_LOSS_T); time_boot_ms of the last input."""
    v.sticks = CENTRED
    v.hold_for(1.0, 10.0)
    ack = v.set_mode(3)
    assert ack.result == ACCEPTED, (ack, v.texts)
    v.wait("the POSCTL heartbeat", lambda: v.mode == MODE_POSITION, 5.0)
    assert v.mode == 3 << 16, hex(v.mode)
    v.sticks = None
    stopped_ms = v.last_sent_ms
    v.hold_for(1.0, 10.0)
    return stopped_ms


def test_position_mode_and_arming_in_it_need_live_manual_control(sticks_vehicle):
    """On the ground: DO_SET_MODE Position without MANUAL_CONTROL is DENIED with
    "Position mode refused: no manual control"; with MANUAL_CONTROL streaming (target 0)
    it is ACCEPTED and the HEARTBEAT says custom_mode 3 << 16; the stream stopped for 1 s
    (> COM_RC_LOSS_T), arming is DENIED with "Arming denied: no manual control input";
    streaming again, arming is accepted."""
    v = sticks_vehicle(lambda s: 0)
    # The estimate valid first (arming is TEMPORARILY_REJECTED until then), in Hold.
    armed_at = _arm_disarm_in_hold(v)

    ack = v.set_mode(3)
    assert ack.result == DENIED, ack
    refused = "Position mode refused: no manual control"
    v.wait(repr(refused), lambda: v.said(refused), 5.0)
    assert v.mode != MODE_POSITION

    stopped_ms = _position_mode_then_silence(v)
    v.wait("the replay window after the first ARM",
           lambda: time.monotonic() - armed_at > REPLAY_WINDOW_S, 10.0)
    ack = v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == DENIED, (ack, v.texts)
    denied = "Arming denied: no manual control input"
    v.wait(repr(denied), lambda: v.said(denied), 5.0)
    print(f"\nstream stopped at {stopped_ms} ms, arming refused by {v.time_ms} ms: {v.texts}")
    v.poll(0.5)
    assert v.armed is False and v.mode == MODE_POSITION

    v.sticks = CENTRED
    v.hold_for(0.5, 10.0)
    ack = v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == ACCEPTED, (ack, v.texts)
    v.wait("armed", lambda: v.armed is True, 5.0)
    ack = v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack.result == ACCEPTED, ack
    v.wait("disarmed", lambda: v.armed is False, 5.0)


def test_rearming_within_3_s_is_judged_again(sticks_vehicle):
    """Arm and disarm in Hold, then Position mode with the stream, the stream stopped for
    0.7 s of vehicle time (> COM_RC_LOSS_T), and ARM again less than 3 s (wall) after the
    first: it is DENIED with "Arming denied: no manual control input", as it is when 3 s
    have passed (test above); it used to be answered ACCEPTED from the duplicate cache."""
    v = sticks_vehicle(lambda s: s.system_id)
    armed_at = _arm_disarm_in_hold(v)
    v.sticks = CENTRED
    v.hold_for(0.3, 5.0)
    ack = v.set_mode(3)
    assert ack.result == ACCEPTED, (ack, v.texts)
    v.sticks = None
    v.hold_for(0.7, 5.0)
    if time.monotonic() - armed_at > 2.8:
        pytest.skip("too slow to be inside the 3 s replay window")
    ack = v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    v.poll(1.0)
    print(f"\nARM {time.monotonic() - armed_at:.2f} s after the first: result {ack.result}, "
          f"armed {v.armed}, texts {v.texts}")
    # Whatever the answer, it must be the truth: ACCEPTED means armed.
    assert ack.result != ACCEPTED or v.armed, (ack.result, v.armed, v.texts)
    assert ack.result == DENIED and v.said("Arming denied: no manual control input"), \
        (ack.result, v.armed, v.texts)


def test_throttle_takes_off_and_a_lost_stream_in_flight_returns(sticks_vehicle):
    """Position mode with MANUAL_CONTROL (target = the system id), armed on the ground:
    full throttle takes off (Takeoff, then Position again at MIS_TAKEOFF_ALT); centred it
    holds; the stream stopped, "manual control lost for 0.5 s: Return" comes 0.5 s (vehicle
    time) after the last input and the mode is Return, not Position; it lands home."""
    v = sticks_vehicle(lambda s: s.system_id)
    takeoff_alt = v.read_param("MIS_TAKEOFF_ALT")
    v.sticks = CENTRED
    v.hold_for(1.0, 10.0)
    ack = v.set_mode(3)
    assert ack.result == ACCEPTED, (ack, v.texts)
    v.wait("the POSCTL heartbeat", lambda: v.mode == MODE_POSITION, 5.0)
    v.arm()
    v.sticks = (0, 0, 1000, 0)
    v.wait("the throttle take-off (0.1 m up)", lambda: v.ned is not None and v.ned[2] > 0.1,
           10.0)
    v.sticks = CENTRED
    v.wait(f"at {takeoff_alt} m in Position mode",
           lambda: v.mode == MODE_POSITION and abs(v.ned[2] - takeoff_alt) < 0.1, 30.0)
    v.hold_for(2.0, 20.0)
    held = v.ned
    assert abs(held[2] - takeoff_alt) < 0.15, held
    assert v.mode == MODE_POSITION and v.armed

    v.sticks = None
    stopped_ms = v.last_sent_ms
    v.wait("the loss message", lambda: any(t.startswith(LOST) for _, _, t in v.texts), 10.0)
    v.wait("a mode other than Position", lambda: v.mode != MODE_POSITION, 5.0)
    ms, sev, text = next(x for x in v.texts if x[2].startswith(LOST))
    after_s = (ms - stopped_ms) * 1e-3
    print(f"\nthrottle take-off to {held[2]:.2f} m; last MANUAL_CONTROL at {stopped_ms} ms, "
          f"{text!r} at {ms} ms ({after_s:.3f} s later, vehicle time), then mode "
          f"{hex(v.mode)}; modes {[hex(m) for m in v.modes_seen]}")
    assert text == "manual control lost for 0.5 s: Return", text
    assert sev <= mavlink.MAV_SEVERITY_WARNING, (sev, text)
    assert v.mode == MODE_RETURN, hex(v.mode)
    # Both moments read off telemetry time_boot_ms (25 Hz wall), each a little behind.
    assert 0.4 <= after_s <= 1.0, (stopped_ms, v.texts)
    v.wait_disarmed(90.0)
    assert v.ned is not None and v.ned[2] < 0.1, v.ned
