"""The shared NED <-> WGS84 helper (azimuthal equidistant, R = 6 371 km)."""

import math

from mambo_gcs import geo


def test_near_home_it_is_the_linear_formula_and_inverts():
    for north, east in [(1.5, 0.0), (0.0, 1.5), (-3.0, 4.0), (250.0, -100.0)]:
        lat, lon = geo.ned_to_global(north, east)
        lin_lat = geo.HOME_LAT_DEG + north / 111195.0
        lin_lon = geo.HOME_LON_DEG + east / (111195.0 * math.cos(math.radians(geo.HOME_LAT_DEG)))
        # Within 1 cm of the linear formula out to 270 m.
        assert abs(lat - lin_lat) < 1e-7 and abs(lon - lin_lon) < 1e-7
        n2, e2 = geo.global_to_ned(lat, lon)
        assert abs(n2 - north) < 1e-6 and abs(e2 - east) < 1e-6
    assert geo.ned_to_global(0.0, 0.0) == (geo.HOME_LAT_DEG, geo.HOME_LON_DEG)
