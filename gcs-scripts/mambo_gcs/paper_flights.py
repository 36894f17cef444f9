"""The paper's §4.3 flights (the orbit and the square), as plain numbers and field dicts.

Every client library builds its own mission items from these: `mission_raw_orbit` gives the
fields of a MissionRaw MissionItem (the same names in MAVSDK 4.1 and in the classic
mavsdk-grpc API), `square_mission_fields` those of a Mission MissionItem without the two
enum fields (each API has its own), and `orbit_legs` / `square_legs` the bare legs from
which make_missions.py writes the mission files of config/missions/.
"""

from __future__ import annotations

from typing import NamedTuple

from mambo_gcs.geo import ned_to_global

NAV_WAYPOINT, NAV_LOITER_TURNS, NAV_LAND, NAV_TAKEOFF = 16, 18, 21, 22
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
NAN = float("nan")

ALT_M = 1.0
ORBIT_CENTRE_NE_M = (0.5, 0.0)
ORBIT_RADIUS_M = 0.5
ORBIT_TURNS = 6
SQUARE_SIDE_M = 1.5
SQUARE_ACCEPT_M = 0.2
SQUARE_HOLD_S = 0.5


class Leg(NamedTuple):
    """One mission item before encoding: a command at (north, east) metres from home."""
    command: int
    north_m: float
    east_m: float
    z_m: float
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = NAN


def orbit_legs(turns: float = ORBIT_TURNS, radius_m: float = ORBIT_RADIUS_M,
               alt_m: float = ALT_M,
               centre_ne_m: tuple[float, float] = ORBIT_CENTRE_NE_M) -> list[Leg]:
    """TAKEOFF, LOITER_TURNS (p1 turns, p3 +radius = clockwise, -radius = anticlockwise)
    about `centre_ne_m` (north, east metres from home), LAND at home."""
    north, east = centre_ne_m
    return [
        Leg(NAV_TAKEOFF, 0.0, 0.0, alt_m),
        Leg(NAV_LOITER_TURNS, north, east, alt_m, param1=float(turns), param3=radius_m,
            param4=0.0),
        Leg(NAV_LAND, 0.0, 0.0, 0.0),
    ]


def square_ne(side_m: float = SQUARE_SIDE_M) -> list[tuple[float, float]]:
    """The square's corners, north/east metres from home, back to the start."""
    return [(0.0, 0.0), (side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)]


def square_legs(side_m: float = SQUARE_SIDE_M, alt_m: float = ALT_M) -> list[Leg]:
    """TAKEOFF, the square's corners as waypoints (hold, acceptance radius), LAND."""
    legs = [Leg(NAV_TAKEOFF, 0.0, 0.0, alt_m)]
    legs += [Leg(NAV_WAYPOINT, n, e, alt_m, param1=SQUARE_HOLD_S, param2=SQUARE_ACCEPT_M)
             for n, e in square_ne(side_m)]
    legs.append(Leg(NAV_LAND, 0.0, 0.0, 0.0))
    return legs


def mission_raw_fields(seq: int, leg: Leg) -> dict:
    """Keyword arguments of a MissionRaw MissionItem for `leg` (frame 6, lat/lon * 1e7)."""
    lat, lon = ned_to_global(leg.north_m, leg.east_m)
    return dict(seq=seq, frame=FRAME_GLOBAL_RELATIVE_ALT_INT, command=leg.command,
                current=1 if seq == 0 else 0, autocontinue=1, param1=leg.param1,
                param2=leg.param2, param3=leg.param3, param4=leg.param4,
                x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=leg.z_m, mission_type=0)


def mission_raw_orbit(turns: float = ORBIT_TURNS, radius_m: float = ORBIT_RADIUS_M,
                      alt_m: float = ALT_M,
                      centre_ne_m: tuple[float, float] = ORBIT_CENTRE_NE_M) -> list[dict]:
    """The orbit as MissionRaw MissionItem keyword arguments, seq 0..2."""
    return [mission_raw_fields(seq, leg)
            for seq, leg in enumerate(orbit_legs(turns, radius_m, alt_m, centre_ne_m))]


def square_mission_fields(side_m: float = SQUARE_SIDE_M, alt_m: float = ALT_M,
                          accept_m: float = SQUARE_ACCEPT_M) -> list[dict]:
    """The square as Mission MissionItem keyword arguments (not fly-through, so MAVSDK
    holds 0.5 s at each corner), less camera_action and vehicle_action."""
    items = []
    for north, east in square_ne(side_m):
        lat, lon = ned_to_global(north, east)
        items.append(dict(
            latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt_m, speed_m_s=NAN,
            is_fly_through=False, gimbal_pitch_deg=NAN, gimbal_yaw_deg=NAN, loiter_time_s=NAN,
            camera_photo_interval_s=NAN, acceptance_radius_m=accept_m, yaw_deg=NAN,
            camera_photo_distance_m=NAN))
    return items
