"""The MAVLink log download protocol against the real autopilot, with both MAVSDK Python
APIs (4.1's native LogFiles: log_download.py; the classic mavsdk-grpc 4.0.5 one:
log_download_classic.py): the flights of a log folder of known pseudorandom files in
PX4's layout are listed with their ids, dates and sizes, and downloaded byte-identical,
directly and through a proxy that loses 20 % of the datagrams each way
(mambo_gcs.lossy). Download times and sizes are printed (pytest -s to see them).

The vehicle stays on the ground, disarmed: MAVSDK needs nothing else for LogFiles.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import queue
import random
import socket
import subprocess
import sys
import threading
import time

import pytest

import log_download
import log_download_classic
from conftest import Sitl
from mambo_gcs import classic_link, mavsdk_link
from mambo_gcs.lossy import LossyProxy
from test_mavproxy import MAVPROXY, Proxy

# (folder, name, size in bytes), listed oldest first: ids 0..3.
LOGS = [("2026-12-23", "09_00_00.ulg", 0),
        ("2026-12-24", "07_15_30.ulg", 4_321),
        ("2026-12-24", "18_44_05.ulg", 300_007),
        ("2027-01-02", "00_00_59.ulg", 2_000_000)]
DATES = ["2026-12-23T09:00:00Z", "2026-12-24T07:15:30Z", "2026-12-24T18:44:05Z",
         "2027-01-02T00:00:59Z"]
LOSS = 0.2


def noise(seed: int, size: int) -> bytes:
    return random.Random(seed).randbytes(size)


def make_logs(log_dir: str) -> list[bytes]:
    """The LOGS files (contents returned, by id) and files that must not be listed."""
    contents = []
    for i, (day, name, size) in enumerate(LOGS):
        os.makedirs(os.path.join(log_dir, day), exist_ok=True)
        data = noise(i, size)
        with open(os.path.join(log_dir, day, name), "wb") as fh:
            fh.write(data)
        contents.append(data)
    day = os.path.join(log_dir, "2026-12-24")
    for decoy in ("notes.txt", "18_44_05.ulg.tmp", "25_00_00.ulg"):
        with open(os.path.join(day, decoy), "wb") as fh:
            fh.write(b"not a log")
    os.symlink(os.path.join(day, "18_44_05.ulg"), os.path.join(day, "20_00_00.ulg"))
    os.makedirs(os.path.join(log_dir, "not-a-date"))
    with open(os.path.join(log_dir, "not-a-date", "10_00_00.ulg"), "wb") as fh:
        fh.write(b"not a log")
    return contents


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture(autouse=True, scope="module")
def _quiet():
    mavsdk_link.quiet_mavsdk_logs()


@pytest.fixture
def vehicle(tmp_path):
    """A running sitl whose log folder holds LOGS (contents by id), on the ground."""
    contents = make_logs(str(tmp_path / "log"))
    s = Sitl(tmp_path)
    try:
        s.connect()
        s.disconnect()
        yield s, contents
    finally:
        rc = s.stop()
    assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"


def run_api(api: str, url: str, out_dir: str, which: str, log_id=None,
            timeout: float = 120.0) -> dict:
    """log_download(_classic).run against `url`."""
    if api == "v4":
        with mavsdk_link.connect(url, 15) as system:
            return log_download.run(system, out_dir, which, log_id, timeout, list_tries=10)

    async def classic():
        async with classic_link.connect(url, 15) as drone:
            return await log_download_classic.run(drone, out_dir, which, log_id, timeout,
                                                  list_tries=10)
    return asyncio.run(classic())


def check_listing(report: dict) -> None:
    got = [(e["id"], e["date"], e["size_bytes"]) for e in report["entries"]]
    assert got == [(i, DATES[i], LOGS[i][2]) for i in range(len(LOGS))]


def check_download(d: dict, contents: list[bytes]) -> None:
    with open(d["path"], "rb") as fh:
        got = fh.read()
    want = contents[d["id"]]
    assert len(got) == len(want) == d["size_bytes"]
    assert hashlib.sha256(got).hexdigest() == hashlib.sha256(want).hexdigest()


@pytest.mark.parametrize("api", ["v4", "classic"])
def test_logfiles_lists_the_flights_and_downloads_them_byte_identical(api, vehicle, tmp_path):
    s, contents = vehicle
    report = run_api(api, s.api_url, str(tmp_path / f"dl-{api}"), "all")
    check_listing(report)
    assert report["list_tries"] == 1
    done = {d["id"]: d for d in report["downloads"]}
    assert done[0] == {"id": 0, "skipped": "empty log"}
    for i in (1, 2, 3):
        check_download(done[i], contents)
        print(f"\n{api}: log {i}: {done[i]['size_bytes']} B in {done[i]['seconds']} s "
              f"({done[i]['kB_s']} kB/s)")


@pytest.mark.parametrize("api", ["v4", "classic"])
def test_logfiles_download_survives_20_percent_datagram_loss_both_ways(api, vehicle,
                                                                       tmp_path):
    s, contents = vehicle
    client_port = free_udp_port()
    # The proxy takes the API link's port: the autopilot's datagrams go through it.
    proxy = LossyProxy(vehicle_port=s.api_port, client_port=client_port, loss=LOSS, seed=17,
                       max_seconds=300)
    with proxy:
        report = run_api(api, f"udpin://127.0.0.1:{client_port}",
                         str(tmp_path / f"lossy-{api}"), "id", 2, timeout=240)
    stats = proxy.stats()
    check_listing(report)
    [d] = report["downloads"]
    check_download(d, contents)
    print(f"\n{api} at {LOSS:.0%} loss: log 2: {d['size_bytes']} B in {d['seconds']} s "
          f"({d['kB_s']} kB/s), listing tries {report['list_tries']} "
          f"({report['list_s']} s); proxy {json.dumps(stats)}")
    # The loss was real, both ways.
    for way in ("to_client", "to_vehicle"):
        assert stats[way]["dropped"] > 0
        assert 0.15 < stats[way]["loss"] < 0.25, stats


@pytest.mark.parametrize("script", [log_download, log_download_classic])
def test_log_download_scripts_print_the_listing_and_a_chosen_download(script, vehicle,
                                                                      tmp_path):
    s, contents = vehicle
    out = tmp_path / "cli"
    done = subprocess.run([sys.executable, script.__file__, "--connect", s.api_url,
                           "--out", str(out), "--id", "1", "--timeout", "60"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    check_listing(report)
    [d] = report["downloads"]
    assert d["id"] == 1 and os.path.basename(d["path"]) == "log_1_2026-12-24T07-15-30Z.ulg"
    check_download(d, contents)


def test_the_lossy_proxy_drops_the_seeded_fraction_each_way():
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    client_port = free_udp_port()
    client.bind(("127.0.0.1", client_port))
    vehicle_port = free_udp_port()
    for sock in (vehicle, client):
        sock.settimeout(0.1)

    def drain(sock) -> int:
        got = 0
        for _ in range(200):
            try:
                sock.recvfrom(100)
                got += 1
            except socket.timeout:
                break
        return got

    batches, per_batch = 20, 100
    got = {"to_client": 0, "to_vehicle": 0}
    with LossyProxy(vehicle_port, client_port, LOSS, seed=3, max_seconds=60) as proxy:
        proxy_client_side = ("127.0.0.1", proxy._client_side.getsockname()[1])
        for b in range(batches):
            for i in range(per_batch):
                vehicle.sendto(b"v%d" % i, ("127.0.0.1", vehicle_port))
            got["to_client"] += drain(client)
            # The client answers to the address it heard from: the proxy's client side.
            for i in range(per_batch):
                client.sendto(b"c%d" % i, proxy_client_side)
            got["to_vehicle"] += drain(vehicle)
    vehicle.close()
    client.close()
    stats = proxy.stats()
    n = batches * per_batch
    for way in ("to_client", "to_vehicle"):
        assert stats[way]["kept"] + stats[way]["dropped"] == n
        assert stats[way]["kept"] == got[way]
        assert 0.17 < stats[way]["loss"] < 0.23, stats


def test_erase_all_log_files_deletes_the_logs_and_keeps_other_files(vehicle, tmp_path):
    s, _ = vehicle
    log_dir = str(tmp_path / "log")
    with mavsdk_link.connect(s.api_url, 15) as system:
        log_files = log_download.LogFiles(system)
        assert len(log_download.list_logs(log_files)[0]) == len(LOGS)
        log_files.erase_all_log_files()
        # MAVSDK sends LOG_ERASE and returns at once; the vehicle answers nothing.
        entries = []
        for _ in range(50):
            entries, _, _ = log_download.list_logs(log_files)
            if not entries:
                break
        assert entries == []
    left = sorted(os.path.relpath(os.path.join(d, f), log_dir)
                  for d, _, files in os.walk(log_dir) for f in files)
    assert left == ["2026-12-24/18_44_05.ulg.tmp", "2026-12-24/20_00_00.ulg",
                    "2026-12-24/25_00_00.ulg", "2026-12-24/notes.txt",
                    "not-a-date/10_00_00.ulg"]
    assert not os.path.exists(os.path.join(log_dir, "2026-12-23"))
    assert not os.path.exists(os.path.join(log_dir, "2027-01-02"))


class LogProxy(Proxy):
    """MAVProxy with only its log module, on `url`."""

    def __init__(self, url, cwd):
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master={url}", "--no-state",
             "--default-modules=log"],
            cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1, start_new_session=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.text = []
        threading.Thread(target=self._read, daemon=True).start()


def test_mavproxy_log_download_all_gets_every_log_byte_identical(vehicle, tmp_path):
    """MAVProxy's `log download all` goes from one log to the next on the short last
    LOG_DATA without checking LOG_DATA's id: nothing of one log may reach the next file."""
    s, contents = vehicle
    # MAVProxy reads about a third of what the vehicle sends and asks again for the rest
    # (2 MB took 11-33 s): the newest log is cut to 200 kB here, before the listing.
    day, name, _ = LOGS[3]
    contents = contents[:3] + [noise(99, 200_000)]
    with open(os.path.join(s.log_dir, day, name), "wb") as fh:
        fh.write(contents[3])
    cwd = tmp_path / "mavproxy"
    cwd.mkdir()
    mp = LogProxy(s.gcs_url, cwd)
    try:
        mp.wait_for(r"Detected vehicle", 20)
        mp.send("log list")
        mp.wait_for(r"Log 3\s+numLogs 4 lastLog 3 size 200000", 20)
        mp.send("log download all")
        # Newest first (MAVProxy pops its queue from the end).
        for i in reversed(range(len(LOGS))):
            line = mp.wait_for(rf"Finished downloading log{i}\.bin", 90)
            print(f"\nMAVProxy: {line.strip()}")
    finally:
        mp.close()
    for i, want in enumerate(contents):
        with open(cwd / f"log{i}.bin", "rb") as fh:
            assert fh.read() == want, f"log{i}.bin"


def _fly_and_land(mav, hold_ms: int = 6000, timeout: float = 90.0) -> None:
    """pymavlink: arm, take off to 1 m, after `hold_ms` of simulated time land, and wait for
    the disarm (the flight's ULog is then closed)."""
    from mambo_gcs.pymavlink_link import mavlink, recv_from_target

    def command(cmd: int, *p: float):
        p = list(p) + [0.0] * (7 - len(p))
        mav.mav.command_long_send(mav.target_system, 1, cmd, 0, *p)

    deadline = time.monotonic() + timeout
    armed_at, landing, last_ms, next_try = None, False, 0, 0.0
    while time.monotonic() < deadline:
        m = recv_from_target(mav, ["HEARTBEAT", "ATTITUDE"], deadline, 0.5)
        if m is None:
            continue
        if m.get_type() == "ATTITUDE":
            last_ms = m.time_boot_ms
            if armed_at is not None and not landing and last_ms >= armed_at + hold_ms:
                command(mavlink.MAV_CMD_NAV_LAND)
                landing = True
            continue
        armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed and armed_at is None:
            armed_at = last_ms
            command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"),
                    float("nan"), 1.0)
        elif not armed and landing:
            return
        elif not armed and armed_at is None and time.monotonic() >= next_try:
            command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            next_try = time.monotonic() + 1.0
    raise AssertionError(f"no take-off and landing within {timeout} s")


@pytest.mark.parametrize("api", ["v4", "classic"])
def test_logfiles_downloads_the_ulog_of_the_flight_just_flown_byte_identical(api, tmp_path):
    from pyulog import ULog
    s = Sitl(tmp_path)
    try:
        _fly_and_land(s.connect(), hold_ms=3000)
        s.disconnect()
        (path,) = [os.path.join(d, f) for d, _, fs in os.walk(s.log_dir) for f in fs]
        with open(path, "rb") as fh:
            on_disk = fh.read()
        report = run_api(api, s.api_url, str(tmp_path / "dl"), "id", 0)
        [entry] = report["entries"]
        assert entry["size_bytes"] == len(on_disk)
        [d] = report["downloads"]
        with open(d["path"], "rb") as fh:
            got = fh.read()
        assert hashlib.sha256(got).digest() == hashlib.sha256(on_disk).digest()
        print(f"\n{api}: the flight's ULog, {len(got)} B in {d['seconds']} s")
    finally:
        rc = s.stop()
    assert rc == 0, s.log()
    u = ULog(d["path"])
    z = u.get_dataset("vehicle_local_position").data["z"]
    assert float(z.min()) < -0.8, "the downloaded log has the climb to 1 m"
