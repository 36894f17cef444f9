"""A `sitl up` per test: its own instance, its own GCS port, SIGINT at teardown (exit 0).

$SITL_BIN is the sitl binary (tests/run-all.sh sets it; default target/release/sitl).
Instances start at 40 + 10 * (pytest-xdist worker number). An instance is only used under an
exclusive flock on $TMPDIR/mambo-sitl/instance-I.lock, the lock the Rust launcher
(`sitl::launcher::free_instance`) takes too, held until the test's sitl has stopped: no two
test processes ever run on one instance. Under that lock, instances whose ports (TCP 4560+I,
UDP 18570+I and the API link's two, `api_ports`) a program outside the scheme holds are skipped; one that binds
them later makes the binaries fail at start, naming the address. The ground station's port is
GCS_PORT_BASE + I: covered by the same lock, and below the kernel's ephemeral range, so no
socket bound to port 0 is ever given it.
"""

from __future__ import annotations

import asyncio
import fcntl
import os
import signal
import socket
import subprocess
import time

import pytest

from mambo_gcs import classic_link, mavsdk_link
from mambo_gcs.pymavlink_link import LinkError, connect

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPTS = os.path.abspath(os.path.join(HERE, ".."))
ROOT = os.path.abspath(os.path.join(SCRIPTS, ".."))
MISSIONS = os.path.join(ROOT, "config", "missions")

_next_instance = [None]


def sitl_bin() -> str:
    return os.environ.get("SITL_BIN", os.path.join(ROOT, "target", "release", "sitl"))


# The ground-station port of instance I is GCS_PORT_BASE + I (24590 .. for the instances
# used here): not one of the fleet's (4560+I, 18570+I, the API ports below, 14550).
GCS_PORT_BASE = 24550


def api_ports(i: int) -> tuple[int, int]:
    """The API link's (bind, remote) UDP ports of instance `i`: PX4's (14580+i, 14540+i) below
    instance 40, (16500+i, 15500+i) from 40 on (autopilot::link::gcs::ports, docs/sitl.md)."""
    return (14580 + i, 14540 + i) if i < 40 else (16500 + i, 15500 + i)


def _lock_path(i: int) -> str:
    # As Rust's std::env::temp_dir(): $TMPDIR, else /tmp.
    return os.path.join(os.environ.get("TMPDIR") or "/tmp", "mambo-sitl", f"instance-{i}.lock")


def _try_lock(i: int):
    """The open lock file of instance `i`, flocked; None if another process holds it."""
    path = _lock_path(i)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fh = open(path, "a")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        return None
    return fh


def _bindable(kind: int, port: int) -> bool:
    """Nothing is bound to 127.0.0.1:`port` now (asked only under the instance's lock)."""
    s = socket.socket(socket.AF_INET, kind)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def _ports_free(i: int) -> bool:
    return (_bindable(socket.SOCK_STREAM, 4560 + i) and _bindable(socket.SOCK_DGRAM, 18570 + i)
            and _bindable(socket.SOCK_DGRAM, api_ports(i)[0])
            and _bindable(socket.SOCK_DGRAM, api_ports(i)[1])
            and _bindable(socket.SOCK_DGRAM, GCS_PORT_BASE + i))


def _ephemeral_range() -> tuple[int, int]:
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range", encoding="ascii") as fh:
            lo, hi = fh.read().split()
            return int(lo), int(hi)
    except (OSError, ValueError):
        return 32768, 60999


def gcs_port(instance: int) -> int:
    """The ground station's UDP port for `instance` (held by its lock)."""
    port = GCS_PORT_BASE + instance
    lo, hi = _ephemeral_range()
    if lo <= port <= hi:
        raise RuntimeError(f"GCS port {port} lies in the ephemeral range {lo}-{hi}")
    return port


def claim_instances(count: int = 1):
    """The first of `count` consecutive instances locked for this process, and their locks
    (close them to release). Each call moves on past the instances it tried."""
    if _next_instance[0] is None:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
        _next_instance[0] = 40 + 10 * int(worker.lstrip("gw") or 0)
    for _ in range(200):
        i = _next_instance[0]
        _next_instance[0] += count
        locks = []
        for j in range(count):
            fh = _try_lock(i + j)
            if fh is None:
                break
            locks.append(fh)
        if len(locks) == count and all(_ports_free(i + j) for j in range(count)):
            return i, locks
        for fh in locks:
            fh.close()
    raise RuntimeError(f"no {count} consecutive sitl instances free and unlocked")


class Sitl:
    """A running `sitl up` and (optionally) a pymavlink link to its GCS port."""

    def __init__(self, tmp_path, speed: str = "max", extra_args=(), env=None, vehicles: int = 1):
        self.bin = sitl_bin()
        if not os.path.exists(self.bin):
            pytest.fail(f"build the release binaries first: {self.bin} is missing")
        # With vehicles > 1: `sitl up --vehicles N`, instances self.instance .. + N - 1.
        # Held until stop(): the instances, their ports and the GCS port are this test's.
        self.instance, self._locks = claim_instances(vehicles)
        if vehicles > 1:
            extra_args = ("--vehicles", str(vehicles), *extra_args)
        self.gcs_port = gcs_port(self.instance)
        self.api_port = api_ports(self.instance)[1]
        self.gcs_url = f"udpin:127.0.0.1:{self.gcs_port}"
        self.api_url = f"udpin://127.0.0.1:{self.api_port}"
        self.system_id = 1 + self.instance
        self.log_path = os.path.join(str(tmp_path), f"sitl-{self.instance}.log")
        # The autopilot's ULog folder and its MAVLink FTP data folder (one subfolder per
        # instance with vehicles > 1), the test's own.
        self.log_dir = os.path.join(str(tmp_path), "log")
        self.data_dir = os.path.join(str(tmp_path), "data")
        self.cmd = [self.bin, "up", "--instance", str(self.instance), "--speed", speed,
                    "--seed", "1", "--gcs-remote", f"127.0.0.1:{self.gcs_port}",
                    "--params", os.path.join(str(tmp_path), "params.toml"),
                    "--log-dir", self.log_dir, "--data-dir", self.data_dir, *extra_args]
        self._env = env
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(self.cmd, cwd=ROOT, stdout=self._log, env=env,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        self.mav = None

    def restart(self, kill: bool = False, timeout: float = 20.0) -> int:
        """Stop this sitl (SIGINT; with `kill`, SIGKILL of its whole process group) and start
        the same command again on the same instance, its locks kept; the log goes on in the
        same file. Returns the exit code of the run that ended."""
        self.disconnect()
        if kill:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5)
        else:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
                pytest.fail(f"sitl did not stop within {timeout} s of SIGINT:\n{self.log()}")
        rc = self.proc.returncode
        self._log.close()
        self._log = open(self.log_path, "a")
        self.proc = subprocess.Popen(self.cmd, cwd=ROOT, stdout=self._log, env=self._env,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        return rc

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        with open(self.log_path, encoding="utf-8", errors="replace") as fh:
            return fh.read()

    def connect(self, timeout: float = 15.0):
        """pymavlink on the GCS port, after the autopilot's first heartbeat."""
        if self.proc.poll() is not None:
            pytest.fail(f"sitl exited {self.proc.returncode}:\n{self.log()}")
        try:
            self.mav = connect(self.gcs_url, timeout)
        except LinkError as e:
            pytest.fail(f"{e}\n{' '.join(self.cmd)}\n{self.log()}")
        assert self.mav.target_system == self.system_id
        return self.mav

    def disconnect(self):
        if self.mav is not None:
            self.mav.close()
            self.mav = None

    def stop(self, timeout: float = 20.0) -> int:
        self.disconnect()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
                self._log.close()
                self._release()
                pytest.fail(f"sitl did not stop within {timeout} s of SIGINT:\n{self.log()}")
        self._log.close()
        self._release()
        return self.proc.returncode

    def _release(self):
        for fh in self._locks:
            fh.close()
        self._locks = []


@pytest.fixture
def sitl(tmp_path):
    """A running sitl (speed max) with `sitl.mav` connected to its GCS link."""
    s = Sitl(tmp_path)
    try:
        s.connect()
        yield s
    finally:
        rc = s.stop()
    assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"


@pytest.fixture
def sitl_nolink(tmp_path):
    """A running sitl (speed max), heartbeat seen, then the GCS port released for a client."""
    s = Sitl(tmp_path)
    try:
        s.connect()
        s.disconnect()
        yield s
    finally:
        rc = s.stop()
    assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"


@pytest.fixture
def make_sitl(tmp_path):
    """Factory: make_sitl(speed) -> a running Sitl (heartbeat seen, GCS port released)."""
    started = []

    def make(speed: str = "max", keep_link: bool = False) -> Sitl:
        s = Sitl(tmp_path, speed)
        started.append(s)
        s.connect()
        if not keep_link:
            s.disconnect()
        return s

    yield make
    codes = [(s, s.stop()) for s in started]
    for s, rc in codes:
        assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"


def mission_path(name: str) -> str:
    return os.path.join(MISSIONS, name)


def fly_classic(tmp_path, speed: str, flight, extra_args=()):
    """Start `sitl up` (heartbeat seen, GCS port released), run `await flight(drone, log)`
    with a classic-API `System` on its API link, stop it (exit 0 asserted) and print the
    flight's log lines; returns what `flight` returned."""
    mavsdk_link.quiet_mavsdk_logs()
    s = Sitl(tmp_path, speed, extra_args=extra_args)
    lines: list[str] = []
    try:
        s.connect()
        s.disconnect()

        async def run():
            async with classic_link.connect(s.api_url, 15) as drone:
                return await flight(drone, lines.append)
        out = asyncio.run(run())
    finally:
        rc = s.stop()
        print("\n" + "\n".join(lines))
    assert rc == 0, f"sitl up exited {rc}:\n{s.log()}"
    return out
