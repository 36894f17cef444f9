#!/usr/bin/env python3
"""Upload a mission file to the autopilot with pymavlink (and optionally read it back).

Usage:
    python gcs-scripts/upload_mission.py FILE [--connect udpin:127.0.0.1:14550]
                                              [--legacy] [--readback] [--timeout S]

FILE is a QGC WPL 110 text file (`.waypoints`, `.txt`) or a QGroundControl `.plan` JSON
file (mission.items, SimpleItem only; params[4]/params[5] are latitude/longitude in degrees).

Every line of a QGC WPL file is uploaded as-is, line N as mission item seq N. ArduPilot
writes a "home" placeholder as line 0; PX4 and this autopilot treat seq 0 as the first
mission item, so a file meant for them starts with a real item (the shipped missions in
config/missions/ start with NAV_TAKEOFF). The script does not drop or rewrite line 0.

The upload is MISSION_COUNT, then one item per MISSION_REQUEST_INT / MISSION_REQUEST the
autopilot sends (re-requests are answered again), then MISSION_ACK. Items go out as
MISSION_ITEM_INT (lat/lon degrees * 1e7), or as legacy float MISSION_ITEM with --legacy.
A refused upload exits 1 and prints the MAV_MISSION_RESULT name. --readback downloads the
mission again (MISSION_REQUEST_LIST, with the same int/legacy item form) and compares
every field; a difference exits 2.

The protocol and the file formats live in the mambo_gcs package (mambo_gcs.mission,
mambo_gcs.pymavlink_link); this module re-exports them under their old names.
"""

from __future__ import annotations

import argparse
import sys

from mambo_gcs.mission import (
    GLOBAL_FRAMES, MISSION_FRAME, Item, MissionError, MissionRefused, as_sent, differences,
    download, f32, format_wpl, item_from_msg, load_mission, load_plan, load_wpl, result_name,
    send_item, upload)
from mambo_gcs.pymavlink_link import LinkError, connect, mavlink

# Re-exported under the names this module had before mambo_gcs, for scripts importing them.
__all__ = ["GLOBAL_FRAMES", "MISSION_FRAME", "Item", "LinkError", "MissionError",
           "MissionRefused", "as_sent", "connect", "differences", "download", "f32",
           "format_wpl", "item_from_msg", "load_mission", "load_plan", "load_wpl", "main",
           "mavlink", "result_name", "send_item", "upload"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="QGC WPL 110 or QGroundControl .plan file")
    ap.add_argument("--connect", default="udpin:127.0.0.1:14550",
                    help="pymavlink connection string (default %(default)s)")
    ap.add_argument("--legacy", action="store_true",
                    help="send legacy float MISSION_ITEM instead of MISSION_ITEM_INT")
    ap.add_argument("--readback", action="store_true",
                    help="download the mission afterwards and compare it")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per step")
    args = ap.parse_args(argv)

    try:
        items = load_mission(args.file)
    except (OSError, ValueError, KeyError) as e:
        print(f"upload_mission: cannot read {args.file}: {e}", file=sys.stderr)
        return 2
    try:
        with connect(args.connect, args.timeout) as master:
            print(f"vehicle: system {master.target_system}; uploading {len(items)} items "
                  f"({'MISSION_ITEM' if args.legacy else 'MISSION_ITEM_INT'})")
            upload(master, items, legacy=args.legacy, timeout=args.timeout)
            print("upload accepted (MAV_MISSION_ACCEPTED)")
            if args.readback:
                got = download(master, legacy=args.legacy, timeout=args.timeout)
                diff = differences(items, got, args.legacy)
                if diff:
                    print("readback differs:\n  " + "\n  ".join(diff), file=sys.stderr)
                    return 2
                print(f"readback: {len(got)} items, identical")
    except MissionRefused as e:
        print(f"upload_mission: refused: {e.name}", file=sys.stderr)
        return 1
    except (LinkError, MissionError) as e:
        print(f"upload_mission: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
