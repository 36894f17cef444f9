"""MAV_CMD_PREFLIGHT_CALIBRATION end to end (docs/mavlink.md, "Commands"): MAVSDK-Python's
calibration example in the classic asyncio API (calibration_classic.py, mavsdk-grpc 4.0.5
and its mavsdk_server) runs the gyroscope, accelerometer, magnetometer and level-horizon
calibrations against `sitl up`; the autopilot simulates each with PX4's `[cal]` STATUSTEXT
protocol, which MAVSDK's Calibration plugin must follow to the end.

The calibrations take a few seconds of wall time each (they run on the link's clock, not
the simulation's), so the whole test stays well under 40 s.
"""

from __future__ import annotations

import json
import time

import calibration_classic

SIDES = ("down", "back", "front", "left", "right", "up")


def test_mavsdk_calibration_example_completes_all_four_with_progress_to_1(sitl_nolink, capsys):
    t0 = time.monotonic()
    rc = calibration_classic.main(["--connect", sitl_nolink.api_url, "--timeout", "15"])
    wall = time.monotonic() - t0
    summary = json.loads(capsys.readouterr().out)
    print(f"\ncalibrations in {wall:.1f} s wall: "
          + ", ".join(f"{k} {v['seconds']} s" for k, v in summary.items()))
    assert rc == 0, summary
    assert list(summary) == ["gyro", "accelerometer", "magnetometer", "level_horizon"]
    for name, c in summary.items():
        assert c["completed"] and c["error"] is None, (name, c)
        # MAVSDK reports "started" as progress 0, then the autopilot's <N>/100, ending at 1.
        assert c["progress"][0] == 0.0, (name, c["progress"])
        assert c["progress"] == sorted(c["progress"]), (name, c["progress"])
        assert c["max_progress"] == 1.0, (name, c["progress"])
        assert c["seconds"] < 6.0, (name, c)
    for name in ("accelerometer", "magnetometer"):
        said = summary[name]["instructions"]
        detected = [t.split()[0] for t in said if t.endswith("orientation detected")]
        assert detected == list(SIDES), (name, said)
        done = [t.split()[0] for t in said if t.endswith("side done, rotate to a different side")]
        assert done == list(SIDES), (name, said)
    assert wall < 30.0
