#!/usr/bin/env python3
"""Live telemetry of the autopilot with pymavlink, one line per second.

Usage:
    python gcs-scripts/watch.py [--connect udpin:127.0.0.1:14550] [--duration S] [--csv FILE]

Each line shows the flight mode (PX4 custom mode), armed state, position (lat/lon, relative
altitude), the battery, and the APID gains the autopilot publishes as NAMED_VALUE_FLOAT
(`kp_x`, `ki_x`, `kd_x`, `r_x`, ... for x, y, z, roll, pitch, yaw). --csv also writes every
line as a CSV row (columns: t_s, mode, armed, lat_deg, lon_deg, rel_alt_m, battery_v,
battery_pct, then the NAMED_VALUE_FLOAT names in sorted order as first seen).
--duration stops after S wall-clock seconds (default: until Ctrl-C).

Functions (Watcher) are importable.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time

from pymavlink import mavutil

mavlink = mavutil.mavlink
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
GAINS = tuple(f"{g}_{a}" for a in AXES for g in ("kp", "ki", "kd"))
BASE_COLUMNS = ["t_s", "mode", "armed", "lat_deg", "lon_deg", "rel_alt_m", "battery_v",
                "battery_pct"]


class Watcher:
    """The latest value of everything watch.py shows, fed message by message."""

    def __init__(self):
        self.mode = "?"
        self.armed = None
        self.lat = self.lon = self.rel_alt = math.nan
        self.battery_v = math.nan
        self.battery_pct = math.nan
        self.named: dict[str, float] = {}
        self.system_id = None

    def feed(self, m) -> None:
        t = m.get_type()
        if t == "HEARTBEAT":
            if m.get_srcComponent() != 1 or m.type == mavlink.MAV_TYPE_GCS:
                return
            self.system_id = m.get_srcSystem()
            self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = mavutil.mode_string_v10(m)
        elif t == "GLOBAL_POSITION_INT":
            self.lat, self.lon = m.lat / 1e7, m.lon / 1e7
            self.rel_alt = m.relative_alt / 1000.0
        elif t == "BATTERY_STATUS":
            cells = [v for v in m.voltages if v != 65535]
            if cells:
                self.battery_v = sum(cells) / 1000.0
            if m.battery_remaining >= 0:
                self.battery_pct = float(m.battery_remaining)
        elif t == "SYS_STATUS" and math.isnan(self.battery_v):
            if m.voltage_battery != 65535:
                self.battery_v = m.voltage_battery / 1000.0
            if m.battery_remaining >= 0:
                self.battery_pct = float(m.battery_remaining)
        elif t == "NAMED_VALUE_FLOAT":
            name = m.name.rstrip("\x00") if isinstance(m.name, str) else m.name
            self.named[name] = float(m.value)

    def row(self, t_s: float, names: list[str]) -> list:
        return [round(t_s, 3), self.mode, self.armed, self.lat, self.lon, self.rel_alt,
                self.battery_v, self.battery_pct] + [self.named.get(n, math.nan) for n in names]

    def line(self) -> str:
        gains = "  ".join(
            f"{a}: kp {self.named.get('kp_' + a, math.nan):.3f} "
            f"ki {self.named.get('ki_' + a, math.nan):.3f} "
            f"kd {self.named.get('kd_' + a, math.nan):.3f}" for a in AXES)
        return (f"{self.mode:<8} {'ARMED' if self.armed else 'disarmed':<8} "
                f"{self.lat:.7f} {self.lon:.7f} {self.rel_alt:6.2f} m  "
                f"bat {self.battery_v:.2f} V {self.battery_pct:.0f}%  | {gains}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default="udpin:127.0.0.1:14550")
    ap.add_argument("--duration", type=float, default=None, help="wall-clock seconds")
    ap.add_argument("--csv", default=None, help="also write the lines to this CSV file")
    ap.add_argument("--heartbeat-timeout", type=float, default=15.0)
    args = ap.parse_args(argv)

    master = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190)
    w = Watcher()
    t0 = time.monotonic()
    while w.system_id is None:
        if time.monotonic() - t0 > args.heartbeat_timeout:
            print(f"watch: no autopilot HEARTBEAT on {args.connect}", file=sys.stderr)
            return 1
        m = master.recv_match(blocking=True, timeout=0.5)
        if m is not None:
            w.feed(m)
    print(f"watching system {w.system_id} on {args.connect}")
    out = writer = None
    names: list[str] = []
    start = time.monotonic()
    next_line = start + 1.0
    try:
        if args.csv:
            out = open(args.csv, "w", newline="", encoding="utf-8")
            writer = csv.writer(out)
        while args.duration is None or time.monotonic() - start < args.duration:
            m = master.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_srcSystem() == w.system_id:
                w.feed(m)
            now = time.monotonic()
            if now >= next_line:
                next_line += 1.0
                print(f"{now - start:6.1f} s  {w.line()}", flush=True)
                if writer is not None:
                    if not names:
                        names = sorted(w.named)
                        writer.writerow(BASE_COLUMNS + names)
                    writer.writerow(w.row(now - start, names))
                    out.flush()
    except KeyboardInterrupt:
        pass
    finally:
        if out is not None:
            out.close()
        master.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
