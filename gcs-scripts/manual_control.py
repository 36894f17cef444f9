#!/usr/bin/env python3
"""Manual control with MAVSDK 4.1.0's native binding: MAVSDK-Python's manual_control
example, made deterministic, flown on the Mambo in Position mode.

Usage:
    python gcs-scripts/manual_control.py [--connect udpin://127.0.0.1:14540] [--rate 20]
                                         [--centred 10] [--forward 5] [--release 6]
                                         [--timeout 120]

The flow (the example's, with fixed sticks instead of random ones):
  * connect, wait for a position estimate;
  * a background thread sends the sticks with ManualControl.set_manual_control_input at
    --rate Hz of wall time for the whole session, centred (x 0, y 0, z 0.5, r 0) first;
  * arm, Action.takeoff() (to MIS_TAKEOFF_ALT), wait until in the air and holding at it;
  * ManualControl.start_position_control() (DO_SET_MODE 1, 3, 0: PX4's POSCTL);
  * --centred s with the sticks centred (the vehicle holds its point);
  * --forward s of full forward stick (x = 1: MPC_VEL_MANUAL along the heading);
  * centred again for --release s (it brakes and holds);
  * the stream stops: after COM_RC_LOSS_T (0.5 s) the autopilot says "manual control lost
    for 0.5 s: Return" and flies NAV_RCL_ACT (Return): home, land, disarm.
Phase lengths are vehicle time (ATTITUDE's time_boot_ms, as MAVSDK's attitude_euler
timestamp), so a flight at `sitl up --speed N` flies the same phases N times faster. At
--speed N the stream is --rate/N Hz of vehicle time: keep it >= 10 Hz there (the 0.5 s
loss timeout is vehicle time), e.g. --rate 40 at --speed 2.

It prints what the vehicle's estimate (telemetry position_velocity_ned) shows: drift in the
centred hold, peak and mean speed forward, braking distance, the time from the last input to
the loss message and the mode change, and returns them with each phase's vehicle times
(µs) in a dict. The simulator's truth of the same phases (`sitl up --sim-log FILE`, read
after sitl stops) is `mambo_gcs.truth.manual_control_figures(Truth(FILE), out["phases"],
out["speed_limit_m_s"])`, which tests/test_manual_control.py judges.

Functions (fly) are importable; the classic-API twin is manual_control_classic.py.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time

from mavsdk.plugins.action import Action, ActionError
from mavsdk.plugins.manual_control import ManualControl
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, Telemetry

from mambo_gcs import mavsdk_link
from mambo_gcs.truth import Truth, manual_control_figures, manual_control_report

CENTRED = (0.0, 0.0, 0.5, 0.0)
FORWARD = (1.0, 0.0, 0.5, 0.0)
LOST_TEXT = "manual control lost for"
# The sender's bound: at most this long a session, s of wall time (at --rate Hz).
MAX_SESSION_S = 900.0
# MPC_VEL_MANUAL if the parameter cannot be read; the stick's acceleration (MPC_ACC_HOR).
DEFAULT_SPEED_M_S = 2.0
ACCEL_M_S2 = 1.0


class Stream(threading.Thread):
    """Sends `sticks` with set_manual_control_input every 1/rate_hz s of wall time until
    stop(), at most rate_hz * MAX_SESSION_S times; keeps the time (wall, and the vehicle's
    from `clock`) of the last one sent and the largest gap between two."""

    def __init__(self, manual: ManualControl, rate_hz: float, clock):
        super().__init__(name="manual-control-stream", daemon=True)
        self.manual, self.period, self.clock = manual, 1.0 / rate_hz, clock
        self.sticks = CENTRED
        self.sent = 0
        self.max_count = int(rate_hz * MAX_SESSION_S)
        self.last_wall: float | None = None
        self.last_us: int | None = None
        self.max_gap_s = 0.0
        self.error: BaseException | None = None
        self._halt = threading.Event()

    def run(self) -> None:
        next_t = time.monotonic()
        try:
            while not self._halt.is_set() and self.sent < self.max_count:
                x, y, z, r = self.sticks
                self.manual.set_manual_control_input(x, y, z, r)
                now = time.monotonic()
                if self.last_wall is not None:
                    self.max_gap_s = max(self.max_gap_s, now - self.last_wall)
                self.last_wall, self.last_us = now, self.clock()
                self.sent += 1
                next_t = max(next_t + self.period, now)
                self._halt.wait(max(next_t - time.monotonic(), 0.0))
        except BaseException as e:  # noqa: BLE001 - reported by the flight's thread
            self.error = e

    def stop(self) -> None:
        """Stop sending and wait for the thread (bounded)."""
        self._halt.set()
        self.join(5.0)

    def check(self) -> None:
        if self.error is not None:
            raise mavsdk_link.FlightError(f"manual control stream failed: {self.error!r}")
        if not self.is_alive() and not self._halt.is_set():
            raise mavsdk_link.FlightError(f"manual control stream ended after {self.sent}")


class Watch:
    """The vehicle's clock (attitude_euler timestamp, µs), and every STATUSTEXT and flight
    mode change with the vehicle time it arrived at, from MAVSDK callbacks."""

    def __init__(self, telemetry: Telemetry):
        self.tel = telemetry
        self.us = 0
        self.texts: list[tuple[int, str]] = []
        self.modes: list[tuple[int, FlightMode]] = []
        self._lock = threading.Lock()
        self._subs = [
            (telemetry.unsubscribe_attitude_euler,
             telemetry.subscribe_attitude_euler(self._attitude)),
            (telemetry.unsubscribe_status_text,
             telemetry.subscribe_status_text(self._text)),
            (telemetry.unsubscribe_flight_mode,
             telemetry.subscribe_flight_mode(self._mode)),
        ]

    def _attitude(self, a, _ud) -> None:
        self.us = max(self.us, int(a.timestamp_us))

    def _text(self, t, _ud) -> None:
        with self._lock:
            self.texts.append((self.us, t.text))

    def _mode(self, m, _ud) -> None:
        with self._lock:
            if not self.modes or self.modes[-1][1] != m:
                self.modes.append((self.us, m))

    def clock(self) -> int:
        return self.us

    def text_at(self, prefix: str) -> tuple[int, str] | None:
        with self._lock:
            return next(((us, t) for us, t in self.texts if t.startswith(prefix)), None)

    def mode_since(self, us: int, pred) -> tuple[int, FlightMode] | None:
        with self._lock:
            return next(((t, m) for t, m in self.modes if t >= us and pred(m)), None)

    def close(self) -> None:
        for unsubscribe, handle in self._subs:
            unsubscribe(handle)
        self._subs = []


def _sample(tel: Telemetry, watch: Watch, track: list) -> None:
    """Append the estimate (t s, n, e, height, vn, ve, vup) if the clock moved on."""
    if track and watch.us <= track[-1][0] * 1e6:
        return
    pv = tel.position_velocity_ned()
    p, v = pv.position, pv.velocity
    track.append((watch.us * 1e-6, p.north_m, p.east_m, -p.down_m,
                  v.north_m_s, v.east_m_s, -v.down_m_s))


def _phase(seconds: float, tel: Telemetry, watch: Watch, stream: Stream, track: list,
           timeout: float) -> tuple[int, int]:
    """Let `seconds` of vehicle time pass while sampling the estimate; (start, end) µs."""
    t0 = watch.us
    end = t0 + int(seconds * 1e6)

    def done() -> bool:
        stream.check()
        _sample(tel, watch, track)
        return watch.us >= end

    mavsdk_link.wait_for(f"{seconds} s of vehicle time", done, timeout, period=0.02)
    return t0, watch.us


def _arm(action: Action, log, timeout: float) -> None:
    """Arm; while the estimate is not valid yet (the autopilot answers
    TEMPORARILY_REJECTED, MAVSDK's COMMAND_DENIED) try again every 0.5 s."""
    tries = []

    def armed() -> bool:
        try:
            action.arm()
        except ActionError as e:
            tries.append(str(e))
            return False
        return True

    try:
        mavsdk_link.wait_for("arming accepted", armed, timeout, period=0.5)
    finally:
        if tries:
            log(f"arm refused {len(tries)} time(s) first: {tries[-1]}")


def _fly_watched(action: Action, tel: Telemetry, manual: ManualControl, watch: Watch,
                 out: dict, rate_hz: float, phases: tuple[float, float, float],
                 timeout: float, log) -> list:
    """The flight itself, from the stream's start to the landing after the loss; the
    estimate's track (see _sample)."""
    centred_s, forward_s, release_s = phases
    takeoff_alt = out["takeoff_alt_m"]
    stream = Stream(manual, rate_hz, watch.clock)
    track: list = []
    try:
        mavsdk_link.wait_for("the vehicle's clock", lambda: watch.us > 0, 10)
        stream.start()
        mavsdk_link.wait_for("the first sticks sent", lambda: stream.sent > 0, 5)
        log(f"sending centred sticks at {rate_hz:g} Hz; MPC_VEL_MANUAL "
            f"{out['speed_limit_m_s']:g} m/s")
        _arm(action, log, 30)
        log("armed")
        action.takeoff()

        def hovering() -> bool:
            stream.check()
            return (tel.in_air() and tel.flight_mode() == FlightMode.HOLD
                    and abs(tel.position().relative_altitude_m - takeoff_alt) < 0.1)

        mavsdk_link.wait_for(f"in the air, holding at {takeoff_alt:g} m", hovering, timeout)
        log(f"holding at {tel.position().relative_altitude_m:.2f} m")
        manual.start_position_control()
        mavsdk_link.wait_for("Position mode (POSCTL)",
                             lambda: tel.flight_mode() == FlightMode.POSCTL, 10)
        log("position control started")

        out["phases"]["centred"] = _phase(centred_s, tel, watch, stream, track, timeout)
        stream.sticks = FORWARD
        out["phases"]["forward"] = _phase(forward_s, tel, watch, stream, track, timeout)
        stream.sticks = CENTRED
        out["phases"]["released"] = _phase(release_s, tel, watch, stream, track, timeout)
        if tel.flight_mode() != FlightMode.POSCTL:
            raise mavsdk_link.FlightError(f"left Position mode: {watch.modes}; "
                                          f"texts {watch.texts}")
    finally:
        stream.stop()
    out["sent"], out["max_gap_s"] = stream.sent, stream.max_gap_s
    stopped_us, stopped_wall = stream.last_us, stream.last_wall
    log(f"stream stopped after {stream.sent} inputs (largest gap {stream.max_gap_s:.3f} s)")

    lost = None

    def returning() -> bool:
        nonlocal lost
        lost = watch.text_at(LOST_TEXT)
        return lost is not None and tel.flight_mode() != FlightMode.POSCTL

    mavsdk_link.wait_for("the manual-control loss and a mode change", returning, 30,
                         period=0.01)
    wall_s = time.monotonic() - stopped_wall
    mode = watch.mode_since(stopped_us, lambda m: m != FlightMode.POSCTL)
    out["loss"] = {
        "text": lost[1],
        "text_after_s": (lost[0] - stopped_us) * 1e-6,
        "mode": mode[1].name if mode else tel.flight_mode().name,
        "mode_after_s": (mode[0] - stopped_us) * 1e-6 if mode else float("nan"),
        "wall_s": wall_s,
    }
    log(f"{lost[1]!r}; mode {out['loss']['mode']}")
    mavsdk_link.wait_for("landed and disarmed after the Return",
                         lambda: not tel.in_air() and not tel.armed(), timeout)
    out["landed"] = True
    out["modes"] = [m.name for _, m in watch.modes]
    out["texts"] = [t for _, t in watch.texts]
    return track


def fly(system, rate_hz: float = 20.0, centred_s: float = 10.0, forward_s: float = 5.0,
        release_s: float = 6.0, timeout: float = 120.0, log=print) -> dict:
    """Stream centred sticks, arm, take off, Position mode, hold, full forward, release,
    stop the stream and wait for the loss action (Return) to land. Returns the figures
    of the estimate, the phase times (vehicle µs) and the loss timing."""
    action, tel, param = Action(system), Telemetry(system), Param(system)
    manual = ManualControl(system)
    out: dict = {"phases": {}, "api": "mavsdk 4.1"}
    mavsdk_link.wait_for("a position estimate",
                         lambda: math.isfinite(tel.position().latitude_deg), 30)
    try:
        speed_limit = param.get_param_float("MPC_VEL_MANUAL")
    except Exception as e:  # noqa: BLE001 - the documented default then
        log(f"MPC_VEL_MANUAL not read ({e}); using {DEFAULT_SPEED_M_S}")
        speed_limit = DEFAULT_SPEED_M_S
    takeoff_alt = param.get_param_float("MIS_TAKEOFF_ALT")
    out["speed_limit_m_s"], out["takeoff_alt_m"] = speed_limit, takeoff_alt
    watch = Watch(tel)
    try:
        track = _fly_watched(action, tel, manual, watch, out, rate_hz,
                             (centred_s, forward_s, release_s), timeout, log)
    finally:
        watch.close()
    p = tel.position_velocity_ned().position
    out["final_estimate_ned"] = (p.north_m, p.east_m, p.down_m)
    log(f"landed and disarmed at n {p.north_m:.2f} e {p.east_m:.2f} (estimate)")
    out["estimate"] = manual_control_figures(Truth.from_samples(track), out["phases"],
                                             speed_limit, ACCEL_M_S2, min_rows=10)
    for line in manual_control_report(out, "estimate"):
        log(line)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default=mavsdk_link.DEFAULT_URL,
                    help="autopilot URL (default %(default)s)")
    ap.add_argument("--rate", type=float, default=20.0,
                    help="manual control inputs a second, wall time (default %(default)s)")
    ap.add_argument("--centred", type=float, default=10.0, help="centred hold, vehicle s")
    ap.add_argument("--forward", type=float, default=5.0, help="full forward, vehicle s")
    ap.add_argument("--release", type=float, default=6.0, help="centred after, vehicle s")
    ap.add_argument("--timeout", type=float, default=120.0, help="wall seconds per wait")
    args = ap.parse_args(argv)
    mavsdk_link.quiet_mavsdk_logs()
    try:
        with mavsdk_link.connect(args.connect, 15) as system:
            fly(system, args.rate, args.centred, args.forward, args.release,
                timeout=args.timeout)
    except Exception as e:  # noqa: BLE001 - the command line reports any failure
        print(f"manual_control: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
