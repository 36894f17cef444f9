#!/usr/bin/env python3
"""Write the shipped missions of config/missions/ (the paper's §4.3 flights).

Usage:
    python gcs-scripts/make_missions.py [--out config/missions] [--check]

- orbit.waypoints:  NAV_TAKEOFF to 1 m, NAV_LOITER_TURNS 6 turns, radius 0.5 m clockwise
                    (param3 = +0.5) around a centre 0.5 m north of home (the circle passes
                    through home) at 1 m, NAV_LAND at home.
- square.waypoints: NAV_TAKEOFF to 1 m, the 1.5 m x 1.5 m square (0,0) -> (1.5,0) ->
                    (1.5,1.5) -> (0,1.5) -> (0,0) north/east metres from home at 1 m,
                    acceptance radius 0.2 m, hold 0.5 s (not fly-through), NAV_LAND.
- square.plan:      the same square as a QGroundControl .plan.
- hundred.waypoints: NAV_TAKEOFF, 98 NAV_WAYPOINTs on a 5 m spiral, NAV_LAND (100 items),
                    for the download-equals-upload test.

All positions use frame 3 (GLOBAL_RELATIVE_ALT) with lat/lon from mambo_gcs.geo; the orbit
and the square are mambo_gcs.paper_flights' (as flown by fly_orbit*.py and fly_square*.py); the
first line is a real item (NAV_TAKEOFF): seq 0 is the first mission item (PX4 convention),
not ArduPilot's home placeholder. --check compares instead of writing (exit 1 if stale).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import replace

from mambo_gcs.geo import HOME_ALT_AMSL_M, HOME_LAT_DEG, HOME_LON_DEG, ned_to_global
from mambo_gcs.mission import Item, format_wpl
from mambo_gcs.paper_flights import (ALT_M, NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, Leg,
                                     orbit_legs, square_legs)

REL = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT


def _item(seq, command, north, east, z, p1=0.0, p2=0.0, p3=0.0, p4=float("nan")):
    lat, lon = ned_to_global(north, east)
    return Item(seq=seq, frame=REL, command=command, current=1 if seq == 0 else 0,
                autocontinue=1, param1=p1, param2=p2, param3=p3, param4=p4,
                x=round(lat, 7), y=round(lon, 7), z=z)


def _from_legs(legs: list[Leg]) -> list[Item]:
    return [_item(seq, leg.command, leg.north_m, leg.east_m, leg.z_m, leg.param1, leg.param2,
                  leg.param3, leg.param4) for seq, leg in enumerate(legs)]


def _renumber(items):
    return [replace(it, seq=i, current=1 if i == 0 else 0) for i, it in enumerate(items)]


def orbit_items() -> list[Item]:
    return _from_legs(orbit_legs())


def square_items() -> list[Item]:
    return _from_legs(square_legs())


def hundred_items() -> list[Item]:
    items = [_item(0, NAV_TAKEOFF, 0.0, 0.0, ALT_M)]
    for k in range(98):
        a = k * 0.7
        r = 0.5 + 4.5 * k / 97
        items.append(_item(0, NAV_WAYPOINT, r * math.cos(a), r * math.sin(a),
                           round(1.0 + 0.01 * k, 2), p1=round(0.1 * (k % 5), 1),
                           p2=round(0.2 + 0.01 * (k % 7), 2),
                           p4=float((k * 15) % 360)))
    items.append(_item(0, NAV_LAND, 0.0, 0.0, 0.0))
    return _renumber(items)


def plan_json(items: list[Item]) -> str:
    def num(v):
        return None if isinstance(v, float) and math.isnan(v) else v
    doc = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2,
            "firmwareType": 12,  # MAV_AUTOPILOT_PX4
            "vehicleType": 2,  # MAV_TYPE_QUADROTOR
            "cruiseSpeed": 0.5,
            "hoverSpeed": 0.5,
            "plannedHomePosition": [HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_AMSL_M],
            "items": [{
                "type": "SimpleItem",
                "doJumpId": it.seq + 1,
                "command": it.command,
                "frame": it.frame,
                "autoContinue": bool(it.autocontinue),
                "params": [num(it.param1), num(it.param2), num(it.param3), num(it.param4),
                           it.x, it.y, it.z],
                "Altitude": it.z,
                "AltitudeMode": 1,
                "AMSLAltAboveTerrain": None,
            } for it in items],
        },
    }
    return json.dumps(doc, indent=4) + "\n"


def outputs() -> dict[str, str]:
    return {
        "orbit.waypoints": format_wpl(orbit_items()),
        "square.waypoints": format_wpl(square_items()),
        "square.plan": plan_json(square_items()),
        "hundred.waypoints": format_wpl(hundred_items()),
    }


def main(argv=None) -> int:
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(here, "..", "config", "missions"))
    ap.add_argument("--check", action="store_true", help="compare, do not write")
    args = ap.parse_args(argv)
    stale = []
    os.makedirs(args.out, exist_ok=True)
    for name, text in outputs().items():
        path = os.path.join(args.out, name)
        if args.check:
            try:
                with open(path, encoding="utf-8") as fh:
                    if fh.read() != text:
                        stale.append(name)
            except FileNotFoundError:
                stale.append(name)
        else:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text)
            print(f"wrote {path}")
    if stale:
        print("stale: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
