//! The local NED frame and its projection to WGS84 (the home point is the origin).
//!
//! The horizontal projection is azimuthal-equidistant on a sphere of radius
//! [`EARTH_RADIUS_M`], the projection PX4 uses for its local position frame: distance and
//! bearing from the origin are kept exactly (on the sphere), so a point `d` metres from home
//! in the NED frame is `d` metres of great-circle distance from home. Altitude is measured
//! down from the origin's altitude: `z = origin.alt_amsl_m − alt_amsl_m`.

use super::wrap_pi;
use crate::flight::guidance::HomeConfig;

/// Radius of the spherical Earth used by the projection, m.
pub const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// Below this angular distance from the origin (rad) the projection's scale factor `c/sin c`
/// is taken as 1 (its error there is below 1e-20).
const TINY_ANGLE_RAD: f64 = 1e-10;

/// A geodetic point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoPoint {
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_amsl_m: f64,
}

impl From<HomeConfig> for GeoPoint {
    fn from(home: HomeConfig) -> Self {
        Self {
            lat_deg: home.lat_deg,
            lon_deg: home.lon_deg,
            alt_amsl_m: home.alt_amsl_m,
        }
    }
}

/// The local NED frame: x north, y east, z down, metres from `origin` (home).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: GeoPoint,
    /// Origin latitude, rad.
    lat0_rad: f64,
    /// Origin longitude, rad.
    lon0_rad: f64,
    sin_lat0: f64,
    cos_lat0: f64,
}

impl LocalFrame {
    /// A frame with its origin at `origin` (latitude and longitude in degrees, altitude in m
    /// AMSL).
    pub fn new(origin: GeoPoint) -> Self {
        let lat0_rad = origin.lat_deg.to_radians();
        let lon0_rad = origin.lon_deg.to_radians();
        Self {
            origin,
            lat0_rad,
            lon0_rad,
            sin_lat0: lat0_rad.sin(),
            cos_lat0: lat0_rad.cos(),
        }
    }

    /// The origin (home).
    pub fn origin(&self) -> GeoPoint {
        self.origin
    }

    /// NED metres of a geodetic point relative to the origin (z = origin alt − alt).
    pub fn to_ned(&self, p: GeoPoint) -> [f64; 3] {
        let lat = p.lat_deg.to_radians();
        let dlon = p.lon_deg.to_radians() - self.lon0_rad;
        let (sin_lat, cos_lat) = lat.sin_cos();
        let (sin_dlon, cos_dlon) = dlon.sin_cos();
        // Unit vector of the point, in the origin's local (north, east, up) axes: `north`
        // and `east` are sin(c) times the direction from the origin, `up` is cos(c), where c
        // is the angular distance. atan2 gives c accurately at any distance (acos would lose
        // half the digits for points a few metres away).
        let north = self.cos_lat0 * sin_lat - self.sin_lat0 * cos_lat * cos_dlon;
        let east = cos_lat * sin_dlon;
        let up = self.sin_lat0 * sin_lat + self.cos_lat0 * cos_lat * cos_dlon;
        let sin_c = north.hypot(east);
        let c = sin_c.atan2(up);
        // Equidistant: the point lies at arc length R·c along its bearing.
        let scale = if c > TINY_ANGLE_RAD { c / sin_c } else { 1.0 };
        [
            EARTH_RADIUS_M * scale * north,
            EARTH_RADIUS_M * scale * east,
            self.origin.alt_amsl_m - p.alt_amsl_m,
        ]
    }

    /// The geodetic point at NED metres `ned` from the origin (the inverse of
    /// [`LocalFrame::to_ned`]).
    pub fn to_geo(&self, ned: [f64; 3]) -> GeoPoint {
        let x_rad = ned[0] / EARTH_RADIUS_M;
        let y_rad = ned[1] / EARTH_RADIUS_M;
        let c = x_rad.hypot(y_rad);
        let alt_amsl_m = self.origin.alt_amsl_m - ned[2];
        if c <= TINY_ANGLE_RAD {
            // Sub-millimetre from the origin: the local tangent plane is exact to 1e-20.
            let lat = self.lat0_rad + x_rad;
            let lon = self.lon0_rad + y_rad / self.cos_lat0;
            return GeoPoint {
                lat_deg: lat.to_degrees(),
                lon_deg: lon.to_degrees(),
                alt_amsl_m,
            };
        }
        let (sin_c, cos_c) = c.sin_cos();
        // Walk the great circle of bearing atan2(y, x) from the origin for an angle c.
        let sin_lat = cos_c * self.sin_lat0 + x_rad * sin_c * self.cos_lat0 / c;
        let lat = sin_lat.clamp(-1.0, 1.0).asin();
        let dlon = (y_rad * sin_c).atan2(c * self.cos_lat0 * cos_c - x_rad * self.sin_lat0 * sin_c);
        let lon = wrap_pi(self.lon0_rad + dlon);
        GeoPoint {
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            alt_amsl_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn home() -> LocalFrame {
        LocalFrame::new(GeoPoint::from(HomeConfig::default()))
    }

    /// Great-circle distance on the same sphere (haversine), m.
    fn haversine_m(a: GeoPoint, b: GeoPoint) -> f64 {
        let (la, lb) = (a.lat_deg.to_radians(), b.lat_deg.to_radians());
        let dlat = lb - la;
        let dlon = (b.lon_deg - a.lon_deg).to_radians();
        let h = (dlat / 2.0).sin().powi(2) + la.cos() * lb.cos() * (dlon / 2.0).sin().powi(2);
        2.0 * EARTH_RADIUS_M * h.sqrt().asin()
    }

    fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    #[test]
    fn the_flat_earth_conversion_of_the_simulator_differs_by_a_millimetre_at_100_m() {
        // The simulator writes GPS fixes with a flat-earth conversion around home; this
        // projection (also the estimator's, since the one-projection refactor) reads them
        // back within 10 µm at 10 m, 1 mm at 100 m and 10 cm at 1 km: below the 1e-7°
        // (≈ 1 cm) quantisation of HIL_GPS within a few hundred metres.
        let f = home();
        let o = f.origin();
        let flat = |ned: [f64; 2]| GeoPoint {
            lat_deg: o.lat_deg + (ned[0] / EARTH_RADIUS_M).to_degrees(),
            lon_deg: o.lon_deg
                + (ned[1] / (EARTH_RADIUS_M * o.lat_deg.to_radians().cos())).to_degrees(),
            alt_amsl_m: o.alt_amsl_m,
        };
        for (d, limit) in [(10.0, 1e-5), (100.0, 1e-3), (1000.0, 0.1)] {
            let mut worst: f64 = 0.0;
            for k in 0..72 {
                let b = f64::from(k) * 5f64.to_radians();
                let ned = [d * b.cos(), d * b.sin()];
                let back = f.to_ned(flat(ned));
                worst = worst.max((back[0] - ned[0]).hypot(back[1] - ned[1]));
            }
            assert!(worst < limit, "{d} m: {worst} m");
            assert!(
                worst > limit / 20.0,
                "{d} m: {worst} m is not the expected size"
            );
        }
    }

    #[test]
    fn the_default_home_is_the_origin_at_zero_ned() {
        let f = home();
        let o = f.origin();
        assert_eq!(o.lat_deg, 47.397742);
        assert_eq!(o.lon_deg, 8.545594);
        assert_eq!(o.alt_amsl_m, 488.0);
        let ned = f.to_ned(o);
        assert!(dist3(ned, [0.0; 3]) < 1e-9, "{ned:?}");
        let back = f.to_geo([0.0; 3]);
        assert_eq!(back.lat_deg, o.lat_deg);
        assert!((back.lon_deg - o.lon_deg).abs() < 1e-12);
    }

    #[test]
    fn round_trips_within_two_km_are_better_than_a_millimetre() {
        let f = home();
        let mut worst: f64 = 0.0;
        for i in 0..=40 {
            for j in 0..=40 {
                let ned = [
                    -2000.0 + 100.0 * i as f64,
                    -2000.0 + 100.0 * j as f64,
                    -50.0 + 2.5 * i as f64,
                ];
                if ned[0].hypot(ned[1]) > 2000.0 {
                    continue;
                }
                let back = f.to_ned(f.to_geo(ned));
                worst = worst.max(dist3(ned, back));
            }
        }
        for ned in [[1.5, 0.0, 0.0], [0.0, 1e-5, 0.0], [1e-7, -1e-7, 0.0]] {
            worst = worst.max(dist3(ned, f.to_ned(f.to_geo(ned))));
        }
        assert!(worst < 1e-3, "worst round trip {worst} m");
        assert!(
            worst < 1e-6,
            "round trip is much better than needed: {worst} m"
        );
    }

    #[test]
    fn a_point_one_and_a_half_metres_north_is_one_and_a_half_metres_north() {
        let f = home();
        let o = f.origin();
        let p = GeoPoint {
            lat_deg: o.lat_deg + (1.5 / EARTH_RADIUS_M).to_degrees(),
            ..o
        };
        let ned = f.to_ned(p);
        assert!((ned[0] - 1.5).abs() < 1e-3, "{ned:?}");
        assert!(ned[1].abs() < 1e-6 && ned[2] == 0.0, "{ned:?}");
    }

    #[test]
    fn altitude_above_home_is_negative_z() {
        let f = home();
        let o = f.origin();
        let p = GeoPoint {
            alt_amsl_m: o.alt_amsl_m + 10.0,
            ..o
        };
        assert_eq!(f.to_ned(p)[2], -10.0);
        assert_eq!(f.to_geo([0.0, 0.0, -1.0]).alt_amsl_m, 489.0);
    }

    #[test]
    fn a_point_one_km_east_is_at_its_haversine_distance() {
        let f = home();
        let o = f.origin();
        // A point on the home parallel, 1 km of parallel arc east.
        let dlon_deg = (1000.0 / (EARTH_RADIUS_M * o.lat_deg.to_radians().cos())).to_degrees();
        let p = GeoPoint {
            lon_deg: o.lon_deg + dlon_deg,
            ..o
        };
        let ned = f.to_ned(p);
        let d_proj = ned[0].hypot(ned[1]);
        let d_hav = haversine_m(o, p);
        assert!((d_proj - d_hav).abs() < 1e-3, "{d_proj} vs {d_hav}");
        // The parallel curves poleward of the great circle: north is a little positive.
        assert!(ned[0] > 0.0 && ned[0] < 0.1, "{ned:?}");
        assert!((ned[1] - 1000.0).abs() < 0.1, "{ned:?}");
        // And the projection's own 1 km east point is 1 km away on the great circle.
        let q = f.to_geo([0.0, 1000.0, 0.0]);
        assert!((haversine_m(o, q) - 1000.0).abs() < 1e-3);
        assert!(q.lon_deg > o.lon_deg && q.lat_deg < o.lat_deg);
    }

    #[test]
    fn works_across_the_antimeridian() {
        let f = LocalFrame::new(GeoPoint {
            lat_deg: -16.0,
            lon_deg: 179.9999,
            alt_amsl_m: 0.0,
        });
        let p = f.to_geo([0.0, 100.0, 0.0]);
        assert!(p.lon_deg < -179.0, "{p:?}");
        let back = f.to_ned(p);
        assert!(dist3(back, [0.0, 100.0, 0.0]) < 1e-6, "{back:?}");
    }
}
