"""MAVLink FTP against the real autopilot: MAVSDK 4.1 (ftp.py) lists the root, downloads a
file from /data byte-identical, uploads one (checked on disk) and is refused outside the
sandbox; MAVProxy 1.8.75 fetches every parameter through @PARAM/param.pck.

The MAVProxy test also measures the parameter download with FTP unanswered, which is how
main behaves (it has no FILE_TRANSFER_PROTOCOL handler): a relay between MAVProxy and the
vehicle drops MAVProxy's FILE_TRANSFER_PROTOCOL frames, so MAVProxy waits for its FTP
request to time out and falls back to PARAM_REQUEST_LIST. Both figures are printed; the
values of both runs must agree.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import threading
import time

import pytest
from mavsdk.plugins.ftp import Ftp, FtpError, FtpResult

import ftp as ftp_script
from conftest import Sitl
from mambo_gcs import mavsdk_link
from test_mavproxy import Proxy

FTP_MSG_ID = 110


@pytest.fixture(autouse=True, scope="module")
def _quiet():
    mavsdk_link.quiet_mavsdk_logs()


@pytest.fixture
def vehicle(tmp_path):
    """A sitl (speed max) with its GCS port released, and MAVSDK 4.1's Ftp on its API link."""
    s = Sitl(tmp_path)
    connection = None
    try:
        s.connect()
        s.disconnect()
        connection = mavsdk_link.connect(s.api_url, 15)
        yield s, Ftp(connection.system)
    finally:
        if connection is not None:
            connection.close()
        rc = s.stop()
    assert rc == 0, f"sitl up exited {rc}:\n{s.log()}"


def test_mavsdk_lists_downloads_uploads_and_is_refused_outside(vehicle, tmp_path):
    sitl, ftp = vehicle
    blob = os.urandom(10_000)
    os.makedirs(sitl.data_dir, exist_ok=True)
    with open(os.path.join(sitl.data_dir, "blob.bin"), "wb") as fh:
        fh.write(blob)

    root = ftp_script.list_dir(ftp, "/")
    assert root == [("@PARAM", "dir", 0), ("data", "dir", 0), ("log", "dir", 0)], root
    data = ftp_script.list_dir(ftp, "/data")
    assert ("blob.bin", "file", 10_000) in data, data

    t0 = time.monotonic()
    got = ftp_script.download(ftp, "/data/blob.bin", str(tmp_path / "dl"))
    dt = time.monotonic() - t0
    with open(got, "rb") as fh:
        assert fh.read() == blob
    print(f"burst download of 10 000 B: {dt:.2f} s")
    got = ftp_script.download(ftp, "/data/blob.bin", str(tmp_path / "dl2"), burst=False)
    with open(got, "rb") as fh:
        assert fh.read() == blob

    # 1 MiB: 32 bursts of 32 KiB (MAVSDK asks for the next at each burst_complete).
    big = os.urandom(1 << 20)
    with open(os.path.join(sitl.data_dir, "big.bin"), "wb") as fh:
        fh.write(big)
    t0 = time.monotonic()
    got = ftp_script.download(ftp, "/data/big.bin", str(tmp_path / "dl"), timeout=60)
    dt = time.monotonic() - t0
    with open(got, "rb") as fh:
        assert fh.read() == big
    print(f"burst download of 1 MiB: {dt:.2f} s, {len(big) / dt / 1e3:.0f} kB/s")
    up_big = tmp_path / "up_big.bin"
    up_big.write_bytes(big[:100_000])
    t0 = time.monotonic()
    ftp_script.upload(ftp, str(up_big), "/data", timeout=60)
    dt = time.monotonic() - t0
    with open(os.path.join(sitl.data_dir, "up_big.bin"), "rb") as fh:
        assert fh.read() == big[:100_000]
    print(f"upload of 100 kB: {dt:.2f} s, {100_000 / dt / 1e3:.0f} kB/s")
    # No flight yet, so no log: the log folder lists empty.
    assert ftp_script.list_dir(ftp, "/log") == []

    up = tmp_path / "up.txt"
    payload = b"uploaded over MAVLink FTP\n" * 40
    up.write_bytes(payload)
    assert ftp_script.upload(ftp, str(up), "/data") == "/data/up.txt"
    with open(os.path.join(sitl.data_dir, "up.txt"), "rb") as fh:
        assert fh.read() == payload
    # A second upload of the same name does not replace the file.
    up.write_bytes(b"other")
    with pytest.raises(FtpError) as err:
        ftp_script.upload(ftp, str(up), "/data")
    assert err.value.result == FtpResult.FILE_EXISTS
    with open(os.path.join(sitl.data_dir, "up.txt"), "rb") as fh:
        assert fh.read() == payload
    # Read only outside /data.
    with pytest.raises(FtpError) as err:
        ftp_script.upload(ftp, str(up), "/log")
    assert err.value.result == FtpResult.FILE_PROTECTED

    # Outside the sandbox: `..` past the root, a host path, a symlink out of /data.
    secret = tmp_path / "secret.txt"
    secret.write_bytes(b"secret")
    os.symlink(secret, os.path.join(sitl.data_dir, "link.txt"))
    for path in [ftp_script.ESCAPE, "/log/../../etc/passwd", str(secret), "/data/link.txt"]:
        result = ftp_script.refused(ftp, path, str(tmp_path / "esc"))
        assert result == FtpResult.FILE_PROTECTED, (path, result)
    with pytest.raises(FtpError) as err:
        ftp_script.list_dir(ftp, "/etc")
    assert err.value.result == FtpResult.FILE_PROTECTED
    # MAVSDK creates its local file before it asks; nothing was written into it.
    for name in ["passwd", "secret.txt", "link.txt"]:
        local = tmp_path / "esc" / name
        assert not local.exists() or local.stat().st_size == 0, name


def test_ftp_script_cli(vehicle, tmp_path):
    sitl, _ftp = vehicle
    local = tmp_path / "note.txt"
    local.write_bytes(b"cli upload\n")
    out = subprocess.run(
        [sys.executable, os.path.join(os.path.dirname(ftp_script.__file__), "ftp.py"),
         "--connect", sitl.api_url, "--put", str(local), "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=90)
    print(out.stdout, out.stderr)
    assert out.returncode == 0, out.stderr
    assert "d         0 data" in out.stdout
    assert re.search(r"get /@PARAM/param.pck -> .*param.pck \(\d+ B\)", out.stdout)
    assert "get /data/../../etc/passwd: refused, FILE_PROTECTED" in out.stdout
    with open(os.path.join(sitl.data_dir, "note.txt"), "rb") as fh:
        assert fh.read() == b"cli upload\n"


def test_ftp_classic_cli(tmp_path):
    s = Sitl(tmp_path)
    try:
        s.connect()
        s.disconnect()
        local = tmp_path / "classic.txt"
        local.write_bytes(b"classic upload\n")
        out = subprocess.run(
            [sys.executable, os.path.join(os.path.dirname(ftp_script.__file__),
                                          "ftp_classic.py"),
             "--connect", s.api_url, "--put", str(local), "--out", str(tmp_path / "out")],
            capture_output=True, text=True, timeout=120)
        print(out.stdout, out.stderr)
        assert out.returncode == 0, out.stderr
        assert "d         0 log" in out.stdout
        assert re.search(r"get /@PARAM/param.pck -> .*param.pck \(\d+ B\)", out.stdout)
        assert "get /data/../../etc/passwd: refused, FILE_PROTECTED" in out.stdout
        with open(os.path.join(s.data_dir, "classic.txt"), "rb") as fh:
            assert fh.read() == b"classic upload\n"
    finally:
        rc = s.stop()
    assert rc == 0, s.log()


class DropFtpRelay:
    """A UDP relay between the vehicle's GCS link and MAVProxy that drops the
    FILE_TRANSFER_PROTOCOL frames MAVProxy sends: FTP unanswered, as on main.

    It binds the port the vehicle speaks to (`vehicle_side`) and forwards to MAVProxy on
    `mavproxy_port`; MAVProxy's replies come back on a second socket and go to the vehicle's
    address. Runs until stop(), each receive bounded by a 0.2 s timeout."""

    def __init__(self, vehicle_side: int, mavproxy_port: int):
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.a.bind(("127.0.0.1", vehicle_side))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.b.bind(("127.0.0.1", 0))
        self.mavproxy = ("127.0.0.1", mavproxy_port)
        self.vehicle = None
        self.dropped = 0
        self._stop = threading.Event()
        self.threads = [threading.Thread(target=self._up, daemon=True),
                        threading.Thread(target=self._down, daemon=True)]
        for t in self.threads:
            t.start()

    def _up(self):
        self.a.settimeout(0.2)
        while not self._stop.is_set():
            try:
                data, addr = self.a.recvfrom(65536)
            except socket.timeout:
                continue
            self.vehicle = addr
            self.b.sendto(data, self.mavproxy)

    def _down(self):
        self.b.settimeout(0.2)
        while not self._stop.is_set():
            try:
                data, _ = self.b.recvfrom(65536)
            except socket.timeout:
                continue
            kept = self._without_ftp(data)
            if kept and self.vehicle is not None:
                self.a.sendto(kept, self.vehicle)

    def _without_ftp(self, data: bytes) -> bytes:
        """The datagram's frames but FILE_TRANSFER_PROTOCOL (MAVLink 1 and 2 framing)."""
        out, i = b"", 0
        while i < len(data):
            if data[i] == 0xFD and i + 10 <= len(data):
                n = 10 + data[i + 1] + 2 + (13 if data[i + 2] & 1 else 0)
                msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            elif data[i] == 0xFE and i + 6 <= len(data):
                n = 6 + data[i + 1] + 2
                msgid = data[i + 5]
            else:
                return out + data[i:]
            if msgid == FTP_MSG_ID:
                self.dropped += 1
            else:
                out += data[i:i + n]
            i += n
        return out

    def stop(self):
        self._stop.set()
        for t in self.threads:
            t.join(2)
        self.a.close()
        self.b.close()


# A `param show *` line: NAME VALUE. MAVProxy's console thread may print its prompt ("MAV> ",
# "LOITER> " after a mode change) before the line or glued to the end of it, before its
# newline: both are allowed (a fresh-clone CI run lost APID_GAIN_BND to "10.0LOITER> ").
PARAM_LINE = re.compile(r"(?:^|> )([A-Z][A-Z0-9_]{0,15})\s+"
                        r"(-?\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|-?nan|-?inf)"
                        r"(?:[A-Z][A-Z0-9_]*> ?)?\s*$")


def fetch_params(url: str, cwd: str, timeout: float) -> tuple[float, float, str, dict]:
    """Start MAVProxy on `url` with its param and ftp modules; the seconds from its start
    and from "online system" to "Received N parameters", that line, and every value
    (`param show *`)."""
    t0 = time.monotonic()
    proxy = Proxy(url, cwd, modules="param,ftp")
    try:
        proxy.wait_for(r"online system \d+", timeout)
        t_online = time.monotonic()
        line = proxy.wait_for(r"Received \d+ parameters", timeout)
        dt = time.monotonic() - t0
        dt_online = time.monotonic() - t_online
        count = int(re.search(r"Received (\d+) parameters", line).group(1))
        proxy.send("param show *")
        values = {}
        end = time.monotonic() + 20
        while len(values) < count and time.monotonic() < end:
            m = PARAM_LINE.search(proxy.wait_for(PARAM_LINE.pattern, 20).strip())
            values[m.group(1)] = float(m.group(2))
        return dt, dt_online, line.strip(), values
    finally:
        proxy.close()


def test_mavproxy_fetches_every_parameter_over_ftp(tmp_path):
    s = Sitl(tmp_path)
    try:
        s.connect()
        s.disconnect()
        # Before: FTP unanswered (main), through the relay.
        relay_port = s.gcs_port
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            mavproxy_port = probe.getsockname()[1]
        relay = DropFtpRelay(relay_port, mavproxy_port)
        try:
            before_s, before_online_s, before_line, before = fetch_params(
                f"udpin:127.0.0.1:{mavproxy_port}", str(tmp_path), 60)
        finally:
            relay.stop()
        # After: FTP answered, MAVProxy straight on the GCS port.
        after_s, after_online_s, after_line, after = fetch_params(s.gcs_url, str(tmp_path), 30)
    finally:
        rc = s.stop()
    print(f"\nparameter download, FTP unanswered (main): {before_s:.1f} s from MAVProxy's "
          f"start, {before_online_s:.1f} s from 'online system' ({before_line}; "
          f"{relay.dropped} FTP frames dropped)")
    print(f"parameter download over FTP (@PARAM/param.pck): {after_s:.1f} s from start, "
          f"{after_online_s:.1f} s from 'online system' ({after_line})")
    assert rc == 0, s.log()
    assert relay.dropped > 0
    assert "(ftp)" not in before_line and after_line.endswith("(ftp)")
    assert len(after) == len(before) > 50, (len(after), len(before))
    for name, v in before.items():
        assert name in after, name
        assert after[name] == pytest.approx(v, rel=1e-6, abs=1e-9), name
    assert after_s < before_s


def test_mavproxy_ftp_commands_list_get_put_and_refuse(tmp_path):
    s = Sitl(tmp_path)
    try:
        s.connect()
        s.disconnect()
        os.makedirs(s.data_dir, exist_ok=True)
        blob = os.urandom(3000)
        with open(os.path.join(s.data_dir, "blob.bin"), "wb") as fh:
            fh.write(blob)
        local = tmp_path / "put.txt"
        local.write_bytes(b"put by MAVProxy\n" * 30)
        proxy = Proxy(s.gcs_url, str(tmp_path), modules="ftp")
        try:
            proxy.wait_for(rf"online system {s.system_id}", 20)
            proxy.send("ftp list /data")
            proxy.wait_for(r"^\s+blob.bin\t3000", 10)
            proxy.send(f"ftp get /data/blob.bin {tmp_path / 'got.bin'}")
            proxy.wait_for(r"Wrote 3000 bytes to", 10)
            proxy.send(f"ftp put {local} /data/put.txt")
            proxy.wait_for(r"Sent file of length 480", 10)
            proxy.send("ftp get /log/../../etc/passwd")
            proxy.wait_for(r"ftp open failed", 10)
        finally:
            proxy.close()
    finally:
        rc = s.stop()
    assert rc == 0, s.log()
    assert (tmp_path / "got.bin").read_bytes() == blob
    # MAVProxy sends TerminateSession after it prints its success: the file is in place once
    # that has arrived, which the sitl's stop (after MAVProxy's exit) guarantees.
    with open(os.path.join(s.data_dir, "put.txt"), "rb") as fh:
        assert fh.read() == local.read_bytes()
    assert not os.path.exists(tmp_path / "passwd") or os.path.getsize(tmp_path / "passwd") == 0
