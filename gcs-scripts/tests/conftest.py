"""A `sitl up` per test: its own instance, its own GCS port, SIGINT at teardown (exit 0).

$SITL_BIN is the sitl binary (tests/run-all.sh sets it; default target/release/sitl).
Instances start at 40 + 10 * (pytest-xdist worker number) and skip any whose ports are taken
(TCP 4560+I, UDP 18570+I, 14580+I, 14540+I).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time

import pytest

from mambo_gcs.pymavlink_link import LinkError, connect

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPTS = os.path.abspath(os.path.join(HERE, ".."))
ROOT = os.path.abspath(os.path.join(SCRIPTS, ".."))
MISSIONS = os.path.join(ROOT, "config", "missions")

_next_instance = [None]


def sitl_bin() -> str:
    return os.environ.get("SITL_BIN", os.path.join(ROOT, "target", "release", "sitl"))


def _free(kind: int, port: int) -> bool:
    s = socket.socket(socket.AF_INET, kind)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _instance_free(i: int) -> bool:
    return (_free(socket.SOCK_STREAM, 4560 + i) and _free(socket.SOCK_DGRAM, 18570 + i)
            and _free(socket.SOCK_DGRAM, 14580 + i) and _free(socket.SOCK_DGRAM, 14540 + i))


def pick_instance(count: int = 1) -> int:
    """The first of `count` consecutive instances whose ports are all free now."""
    if _next_instance[0] is None:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
        _next_instance[0] = 40 + 10 * int(worker.lstrip("gw") or 0)
    for _ in range(200):
        i = _next_instance[0]
        _next_instance[0] += count
        if all(_instance_free(i + j) for j in range(count)):
            return i
    raise RuntimeError(f"no {count} free consecutive sitl instances")


class Sitl:
    """A running `sitl up` and (optionally) a pymavlink link to its GCS port."""

    def __init__(self, tmp_path, speed: str = "max", extra_args=(), env=None, vehicles: int = 1):
        self.bin = sitl_bin()
        if not os.path.exists(self.bin):
            pytest.fail(f"build the release binaries first: {self.bin} is missing")
        # With vehicles > 1: `sitl up --vehicles N`, instances self.instance .. + N - 1.
        self.instance = pick_instance(vehicles)
        if vehicles > 1:
            extra_args = ("--vehicles", str(vehicles), *extra_args)
        self.gcs_port = free_udp_port()
        self.api_port = 14540 + self.instance
        self.gcs_url = f"udpin:127.0.0.1:{self.gcs_port}"
        self.api_url = f"udpin://127.0.0.1:{self.api_port}"
        self.system_id = 1 + self.instance
        self.log_path = os.path.join(str(tmp_path), f"sitl-{self.instance}.log")
        self.cmd = [self.bin, "up", "--instance", str(self.instance), "--speed", speed,
                    "--seed", "1", "--gcs-remote", f"127.0.0.1:{self.gcs_port}",
                    "--params", os.path.join(str(tmp_path), "params.toml"), *extra_args]
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(self.cmd, cwd=ROOT, stdout=self._log, env=env,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        self.mav = None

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
                pytest.fail(f"sitl did not stop within {timeout} s of SIGINT:\n{self.log()}")
        self._log.close()
        return self.proc.returncode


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
