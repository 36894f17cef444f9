"""Home position and local NED <-> WGS84 conversion shared by the ground-station scripts.

The autopilot's home is PX4 SITL's default (config/autopilot/mambo.toml [home]). Positions
are converted with the azimuthal equidistant projection on a sphere of radius 6 371 km, the
same projection the autopilot's guidance uses (autopilot/src/flight/guidance/geo.rs) and
PX4's map_projection. Near home it reduces to lat = home_lat + north/111195 deg,
lon = home_lon + east/(111195 cos(home_lat)) deg.
"""

from __future__ import annotations

import math

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594
HOME_ALT_AMSL_M = 488.0
EARTH_RADIUS_M = 6_371_000.0


def ned_to_global(north_m: float, east_m: float,
                  lat0_deg: float = HOME_LAT_DEG,
                  lon0_deg: float = HOME_LON_DEG) -> tuple[float, float]:
    """Latitude and longitude (degrees) of the point `north_m`, `east_m` from the origin."""
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    c = math.hypot(north_m, east_m) / EARTH_RADIUS_M
    if c == 0.0:
        return lat0_deg, lon0_deg
    az = math.atan2(east_m, north_m)
    lat = math.asin(math.sin(lat0) * math.cos(c) + math.cos(lat0) * math.sin(c) * math.cos(az))
    lon = lon0 + math.atan2(math.sin(az) * math.sin(c) * math.cos(lat0),
                            math.cos(c) - math.sin(lat0) * math.sin(lat))
    return math.degrees(lat), math.degrees(lon)


def global_to_ned(lat_deg: float, lon_deg: float,
                  lat0_deg: float = HOME_LAT_DEG,
                  lon0_deg: float = HOME_LON_DEG) -> tuple[float, float]:
    """North and east metres of `lat_deg`, `lon_deg` from the origin (inverse of the above)."""
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    dlon = lon - lon0
    cos_c = math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * math.cos(dlon)
    c = math.acos(max(-1.0, min(1.0, cos_c)))
    if c == 0.0:
        return 0.0, 0.0
    k = c / math.sin(c)
    north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * math.cos(dlon))
    east = k * math.cos(lat) * math.sin(dlon)
    return north * EARTH_RADIUS_M, east * EARTH_RADIUS_M
