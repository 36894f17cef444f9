"""Findings 2, 4 and 8 (part) of issue 18, against the real binaries, with raw UDP sockets
and pymavlink's parser (no MAVProxy, no MAVSDK): what an outside probe did.

- Commands: an accepted command is answered again, not carried out again, only for its
  retransmission (same sender, command, parameters, `confirmation` equal or higher) with no
  other command accepted in between, from anyone.
- Amplification: a 10 s flood of datagrams of 64 PARAM_REQUEST_LISTs (896 bytes) on the GCS
  link, at 1x: ATTITUDE on the API link keeps >= 80 Hz (wall clock, 1 s windows) and another
  client's PARAM_REQUEST_READ is answered within 200 ms (wall).
- Telemetry peers: two ground stations sending heartbeats both keep their telemetry while a
  third sender without heartbeats sends requests (it gets its answers only).

The flood test measures wall-clock rates (the issue's figures) and prints them; the others
count messages, not time.
"""

from __future__ import annotations

import multiprocessing
import os
import socket
import statistics
import time

import pytest

from conftest import Sitl, api_ports
from pymavlink.dialects.v20 import common as mavlink2

MAV = mavlink2
MESSAGE_INTERVAL = MAV.MAV_CMD_SET_MESSAGE_INTERVAL
HIGHRES_IMU = MAV.MAVLINK_MSG_ID_HIGHRES_IMU


class Client:
    """A UDP socket of its own talking MAVLink 2 to one of the vehicle's links."""

    def __init__(self, port: int, system: int, component: int = 190, bind: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", bind))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", port)
        self.mav = MAV.MAVLink(None, srcSystem=system, srcComponent=component)
        self.mav.robust_parsing = True
        self.parser = MAV.MAVLink(None)
        self.parser.robust_parsing = True

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def heartbeat(self) -> None:
        self.send(MAV.MAVLink_heartbeat_message(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID,
                                                0, 0, 0, 3))

    def command(self, command: int, params, target: int, confirmation: int = 0) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(MAV.MAVLink_command_long_message(target, 1, command, confirmation, *p))

    def drain(self) -> list:
        """Every message received so far."""
        out = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return out
            out.extend(m for m in (self.parser.parse_buffer(data) or []) if m is not None)

    def close(self) -> None:
        self.sock.close()


def collect(clients, seconds: float, every=None, period: float = 0.05):
    """Messages each client received over `seconds` (wall), calling `every()` each
    `period`; bounded by the duration."""
    got = [[] for _ in clients]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if every is not None:
            every()
        time.sleep(period)
        for g, c in zip(got, clients):
            g.extend(c.drain())
    return got


def acks(msgs, command):
    return [m.result for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == command]


def count(msgs, kind: str) -> int:
    return sum(1 for m in msgs if m.get_type() == kind)


def test_a_stream_set_on_off_on_by_two_senders_ends_on(sitl_nolink):
    # GCS A turns HIGHRES_IMU on (50 Hz), GCS B turns it off, A turns it on again, all
    # within the 3 s duplicate window: the last word is "on" and the stream must run. (Main
    # answered A's second request from the window, ACCEPTED, and left the stream off.)
    port = 18570 + sitl_nolink.instance
    a, b = Client(port, 255), Client(port, 254)
    sysid = sitl_nolink.system_id
    try:
        for c in (a, b):
            c.heartbeat()
        a.command(MESSAGE_INTERVAL, [HIGHRES_IMU, 20000], sysid)
        got_a = collect([a], 0.3)[0]
        b.command(MESSAGE_INTERVAL, [HIGHRES_IMU, -1], sysid)
        got_b = collect([b], 0.3)[0]
        a.command(MESSAGE_INTERVAL, [HIGHRES_IMU, 20000], sysid)
        got = collect([a], 0.3)[0]
        assert acks(got_a, MESSAGE_INTERVAL) == [MAV.MAV_RESULT_ACCEPTED]
        assert acks(got_b, MESSAGE_INTERVAL) == [MAV.MAV_RESULT_ACCEPTED]
        assert acks(got, MESSAGE_INTERVAL) == [MAV.MAV_RESULT_ACCEPTED]
        # The stream runs: 50 Hz of wall-clock time over 1 s, far more than a straggler.
        n = count(collect([a], 1.0)[0], "HIGHRES_IMU")
        assert n >= 20, f"HIGHRES_IMU after on/off/on: {n} in 1 s"
        # A retransmission of that last "on" (confirmation 1) is answered, and a new "off"
        # from A (confirmation 0) is carried out: the stream stops.
        a.command(MESSAGE_INTERVAL, [HIGHRES_IMU, 20000], sysid, confirmation=1)
        assert acks(collect([a], 0.3)[0], MESSAGE_INTERVAL) == [MAV.MAV_RESULT_ACCEPTED]
        a.command(MESSAGE_INTERVAL, [HIGHRES_IMU, -1], sysid)
        collect([a], 0.3)
        n = count(collect([a], 1.0)[0], "HIGHRES_IMU")
        assert n == 0, f"HIGHRES_IMU after off: {n} in 1 s"
    finally:
        a.close()
        b.close()


def test_two_heartbeating_gcs_keep_telemetry_while_a_third_sender_sends_requests(sitl_nolink):
    # Two ground stations on the GCS link, heartbeats at 1 Hz; a third socket with no
    # heartbeat reads a parameter every 50 ms. Both stations get every broadcast the link's
    # remote gets; the third gets its PARAM_VALUEs and no telemetry. (Main sent the
    # broadcasts to the last sender only: the stations got almost none.)
    port = 18570 + sitl_nolink.instance
    remote = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    remote.bind(("127.0.0.1", sitl_nolink.gcs_port))
    remote.setblocking(False)
    listener = Client(port, 250)
    listener.sock.close()
    listener.sock = remote
    g1, g2, probe = Client(port, 255), Client(port, 254), Client(port, 200)
    sysid = sitl_nolink.system_id
    ticks = [0]

    def traffic():
        ticks[0] += 1
        if ticks[0] % 20 == 1:
            g1.heartbeat()
            g2.heartbeat()
        probe.send(MAV.MAVLink_param_request_read_message(sysid, 1, b"MIS_TAKEOFF_ALT", -1))

    try:
        collect([listener, g1, g2, probe], 1.0, traffic)
        got = collect([listener, g1, g2, probe], 3.0, traffic)
        n = [count(m, "ATTITUDE") for m in got]
        print(f"\nATTITUDE in 3 s: remote {n[0]}, gcs1 {n[1]}, gcs2 {n[2]}, probe {n[3]}; "
              f"probe PARAM_VALUEs {count(got[3], 'PARAM_VALUE')}")
        assert n[0] >= 20, f"the remote itself got {n[0]} ATTITUDE in 3 s"
        for i in (1, 2):
            assert n[i] >= 0.9 * n[0], f"gcs{i} got {n[i]} ATTITUDE, the remote {n[0]}"
        assert n[3] == 0, f"the probe got {n[3]} ATTITUDE"
        assert count(got[3], "PARAM_VALUE") >= 30
    finally:
        for c in (listener, g1, g2, probe):
            c.close()


FLOOD_S = 10.0
FLOOD_MAX_DATAGRAMS = 3_000_000


def _flood(port: int, system_id: int, seconds: float, limit: int, sent) -> None:
    """Datagrams of 64 PARAM_REQUEST_LISTs (MAVLink 2, 14 bytes each: 896 bytes) to `port`,
    as fast as this loop goes, for `seconds` or `limit` datagrams."""
    mav = MAV.MAVLink(None, srcSystem=66, srcComponent=190)
    frame = b"".join(MAV.MAVLink_param_request_list_message(system_id, 1).pack(mav)
                     for _ in range(64))
    assert len(frame) == 896
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    end = time.monotonic() + seconds
    n = 0
    while n < limit and time.monotonic() < end:
        for _ in range(100):
            try:
                s.sendto(frame, ("127.0.0.1", port))
            except OSError:
                pass
        n += 100
    sent.value = n
    s.close()


# Wall-clock rates under a flood: run alone, after the tests that run two at a time.
@pytest.mark.serial
@pytest.mark.skipif(os.environ.get("SITL_SKIP_FLOOD") == "1", reason="SITL_SKIP_FLOOD=1")
def test_a_param_list_flood_keeps_api_attitude_and_answers_another_clients_read(tmp_path):
    s = Sitl(tmp_path, speed="1")
    flooder = None
    api = reader = None
    try:
        s.connect()
        s.disconnect()
        sysid = s.system_id
        api_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        api_sock.bind(("127.0.0.1", s.api_port))
        api_sock.setblocking(False)
        api = Client(api_ports(s.instance)[0], 251)
        api.sock.close()
        api.sock = api_sock
        reader = Client(18570 + s.instance, 252)
        collect([api, reader], 1.0)
        sent = multiprocessing.Value("q", 0)
        flooder = multiprocessing.Process(
            target=_flood, args=(18570 + s.instance, sysid, FLOOD_S, FLOOD_MAX_DATAGRAMS, sent))
        flooder.start()
        t0 = time.monotonic()
        windows: list[int] = []
        window_end = t0 + 1.0
        in_window = 0
        latencies: list[float] = []
        lost = 0
        asked = None
        next_read = t0 + 0.25
        while time.monotonic() < t0 + FLOOD_S:
            now = time.monotonic()
            if asked is None and now >= next_read:
                reader.send(MAV.MAVLink_param_request_read_message(sysid, 1, b"MIS_TAKEOFF_ALT", -1))
                asked = now
            if asked is not None:
                got = [m for m in reader.drain() if m.get_type() == "PARAM_VALUE"
                       and m.param_id == "MIS_TAKEOFF_ALT"]
                if got:
                    latencies.append(time.monotonic() - asked)
                    asked, next_read = None, time.monotonic() + 0.25
                elif now - asked > 1.0:
                    lost += 1
                    asked, next_read = None, now
            in_window += count(api.drain(), "ATTITUDE")
            if now >= window_end:
                windows.append(in_window)
                in_window, window_end = 0, window_end + 1.0
            time.sleep(0.002)
        flooder.join(10)
        print(f"\nflood: {sent.value} datagrams of 64 PARAM_REQUEST_LIST in {FLOOD_S} s "
              f"({sent.value / FLOOD_S:.0f}/s); API ATTITUDE per 1 s window (wall): "
              f"{windows}, min {min(windows)}, median {statistics.median(windows)}; "
              f"PARAM_REQUEST_READ answered {len(latencies)}, lost {lost}, latency ms: "
              f"max {1000 * max(latencies, default=float('nan')):.1f}, median "
              f"{1000 * statistics.median(latencies) if latencies else float('nan'):.1f}")
        assert sent.value >= 10_000, "the flood did not run"
        assert min(windows) >= 80, f"API ATTITUDE per second during the flood: {windows}"
        assert lost == 0 and latencies, f"reads lost: {lost}, answered {len(latencies)}"
        assert max(latencies) <= 0.200, f"read latencies (s): {latencies}"
    finally:
        if flooder is not None and flooder.is_alive():
            flooder.terminate()
            flooder.join(5)
        for c in (api, reader):
            if c is not None:
                c.close()
        rc = s.stop()
    assert rc == 0, f"sitl up exited {rc}:\n{s.log()}"
