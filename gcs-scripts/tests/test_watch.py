"""watch.py against a running sitl: one line a second, the APID gains in the CSV."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import watch
from mambo_gcs.geo import global_to_ned


def test_watch_prints_a_line_a_second_and_writes_the_gains(sitl_nolink, tmp_path):
    path = tmp_path / "watch.csv"
    done = subprocess.run([sys.executable, watch.__file__, "--connect", sitl_nolink.gcs_url,
                           "--duration", "3.5", "--csv", str(path)],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = [ln for ln in done.stdout.splitlines() if " s  " in ln]
    assert 3 <= len(lines) <= 4, done.stdout
    rows = list(csv.DictReader(path.open()))
    assert 3 <= len(rows) <= 4
    last = rows[-1]
    for gain in watch.GAINS:
        assert gain in last, f"no NAMED_VALUE_FLOAT {gain}: columns {list(last)}"
        assert math.isfinite(float(last[gain])), (gain, last[gain])
    for axis in watch.AXES:
        assert f"r_{axis}" in last
    assert last["armed"] == "False"
    north, east = global_to_ned(float(last["lat_deg"]), float(last["lon_deg"]))
    assert math.hypot(north, east) < 0.5
    assert abs(float(last["rel_alt_m"])) < 0.2
    assert 3.0 < float(last["battery_v"]) < 4.5 and 0 < float(last["battery_pct"]) <= 100
    assert last["mode"] != "?"
