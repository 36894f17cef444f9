"""MAVProxy 1.8.75 headless: `wp load` a waypoint file and `wp list` it back.

Commands are piped into stdin (spec/mavlink.md §4: `--cmd` runs before the link is up).
MAVProxy 1.8.75 with `--non-interactive` does not read stdin at all (nothing is executed,
`exit` included), so the pipe is used without it. The rc after `exit` is not meaningful.
"""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time

from conftest import ROOT, mission_path
from mambo_gcs import mission as um

MAVPROXY = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")


class Proxy:
    def __init__(self, url, cwd, modules="wp,arm,cmdlong,mode"):
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master={url}", "--no-state",
             f"--default-modules={modules}"],
            cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1, start_new_session=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.text = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line)

    def send(self, cmd):
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def wait_for(self, pattern, timeout):
        end = time.monotonic() + timeout
        rx = re.compile(pattern)
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.text.append(line)
            if rx.search(line):
                return line
        raise AssertionError(f"MAVProxy never printed /{pattern}/ within {timeout} s:\n"
                             + "".join(self.text))

    def close(self):
        try:
            self.send("exit")
        except (BrokenPipeError, OSError):
            pass
        try:
            self.proc.wait(3)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)


def test_mavproxy_loads_and_lists_the_square(sitl_nolink, tmp_path):
    items = um.load_mission(mission_path("square.waypoints"))
    proxy = Proxy(sitl_nolink.gcs_url, str(tmp_path))
    try:
        t0 = time.monotonic()
        proxy.wait_for(rf"online system {sitl_nolink.system_id}", 20)
        print(f"online after {time.monotonic() - t0:.1f} s")
        time.sleep(1.0)  # let the wp module finish its own start-up requests
        proxy.send(f"wp load {mission_path('square.waypoints')}")
        proxy.wait_for(r"Loaded 7 waypoints from", 10)
        proxy.wait_for(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 15)
        proxy.send("wp list")
        proxy.wait_for(r"Requesting 7 waypoints", 10)
        listed = [proxy.wait_for(r"^\s*\d+ \d+ -?\d+\.\d+ -?\d+\.\d+ ", 10) for _ in items]
        print(f"listed after {time.monotonic() - t0:.1f} s")
    finally:
        t1 = time.monotonic()
        proxy.close()
        print(f"exit took {time.monotonic() - t1:.1f} s")
    for it, line in zip(items, listed):
        f = line.split()
        assert int(f[0]) == it.command and int(f[1]) == it.frame, line
        assert abs(float(f[2]) - it.x) < 1e-7 and abs(float(f[3]) - it.y) < 1e-7, line
        assert abs(float(f[4]) - it.z) < 1e-6, line
        assert f"p1={it.param1}" in line and f"p2={it.param2}" in line, line
    assert ROOT  # imported for the sys.path set-up in conftest
