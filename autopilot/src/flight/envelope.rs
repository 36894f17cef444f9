//! The flight envelope of the simulated Mambo: the most a client may ask of it. Inside it
//! everything is flown (`sitl/tests/envelope.rs` flies its corners with each law); outside
//! it a command, a mission item or a parameter is refused with the MAVLink result and a
//! STATUSTEXT that names the limit ([`Envelope::refusal`], the mission validator, the
//! parameter table). The configuration may set tighter limits, never wider ones.
//!
//! Why these numbers, from the physics of `config/airframes/mambo.toml` (checked by the
//! test `the_mambo_physics_has_room_for_the_envelope`): thrust-to-weight 2.1, so a 2 m/s climb
//! against 0.02 N of drag needs 1.03 g; at 5 m/s the 0.05 N of drag needs 4.6° of tilt,
//! and accelerating at the speed profile's 2 m/s² on top 16° (1.04 g), within the
//! controller's 28.6° (`outer.max_tilt_rad`). The height is set by the sensors: the flow is
//! simulated to 30 m, but its horizontal error grows with the height (0.3 m in 30 s at
//! 10 m, `docs/estimation.md`), and the baro alone holds it above the sonar's 4 m.

use crate::refusal;

/// Highest height above home, m.
pub const MAX_HEIGHT_M: f64 = 10.0;
/// Highest horizontal speed, m/s.
pub const MAX_SPEED_M_S: f64 = 5.0;
/// Highest climb rate, m/s.
pub const MAX_CLIMB_M_S: f64 = 2.0;
/// Highest descent rate, m/s.
pub const MAX_DESCENT_M_S: f64 = 1.0;
/// Highest centripetal acceleration of an orbit (speed² / radius), m/s²: the speed
/// profile's 2 m/s² and a margin, well inside the 5.4 m/s² of the tilt limit.
pub const MAX_ORBIT_ACCEL_M_S2: f64 = 2.5;

/// The limits a request is checked against (the configuration's, within the constants).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Highest height above home, m.
    pub max_height_m: f64,
    /// Highest horizontal speed, m/s.
    pub max_speed_m_s: f64,
}

impl Envelope {
    /// Why a flight to height `height_m` above home (None = unchanged) at horizontal
    /// `speed_m_s` (None = unchanged) on a circle of `orbit_radius_m` (None = not an orbit)
    /// is outside the envelope, as the operator's message after `what` ("Reposition",
    /// "Orbit", "Speed"); None when it is inside.
    pub fn refusal(
        &self,
        what: &str,
        height_m: Option<f64>,
        speed_m_s: Option<f64>,
        orbit_radius_m: Option<f64>,
    ) -> Option<String> {
        if let Some(h) = height_m.filter(|h| h.is_finite()) {
            if h > self.max_height_m {
                let why = format_args!("{h:.1} m above the {:.1} m limit", self.max_height_m);
                return Some(refusal::text(what, why));
            }
            if h < 0.0 {
                return Some(refusal::text(what, format_args!("{:.1} m below home", -h)));
            }
        }
        if let Some(v) = speed_m_s.filter(|v| v.is_finite()) {
            if v > self.max_speed_m_s {
                return Some(refusal::over_limit(what, v, self.max_speed_m_s, "m/s"));
            }
            if let Some(r) = orbit_radius_m.filter(|r| r.is_finite() && *r > 0.0) {
                let a = v * v / r;
                if a > MAX_ORBIT_ACCEL_M_S2 {
                    let why = format_args!("v^2/r {a:.1}, limit {MAX_ORBIT_ACCEL_M_S2:.1} m/s^2");
                    return Some(refusal::text(what, why));
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const E: Envelope = Envelope {
        max_height_m: MAX_HEIGHT_M,
        max_speed_m_s: MAX_SPEED_M_S,
    };

    #[test]
    fn the_corners_of_the_envelope_are_inside_it() {
        assert_eq!(E.refusal("Reposition", Some(10.0), Some(5.0), None), None);
        assert_eq!(E.refusal("Orbit", Some(1.0), Some(0.5), Some(0.5)), None);
        assert_eq!(E.refusal("Orbit", Some(1.0), Some(1.1), Some(0.5)), None);
        assert_eq!(E.refusal("Speed", None, None, None), None);
    }

    #[test]
    fn every_message_fits_one_statustext() {
        for (h, v, r) in [
            (Some(99.9), None, None),
            (Some(-99.9), None, None),
            (None, Some(99.9), None),
            (None, Some(4.9), Some(0.05)),
        ] {
            let text = E.refusal("Reposition", h, v, r).unwrap();
            assert!(text.len() <= 50, "{text}");
        }
    }

    #[test]
    fn outside_it_the_message_names_the_limit() {
        assert_eq!(
            E.refusal("Reposition", Some(12.0), None, None).as_deref(),
            Some("Reposition refused: 12.0 m above the 10.0 m limit")
        );
        assert_eq!(
            E.refusal("Reposition", Some(-2.0), None, None).as_deref(),
            Some("Reposition refused: 2.0 m below home")
        );
        assert_eq!(
            E.refusal("Speed", None, Some(6.0), None).as_deref(),
            Some("Speed refused: 6.0 m/s, limit 5.0 m/s")
        );
        assert_eq!(
            E.refusal("Orbit", Some(1.0), Some(2.0), Some(0.5))
                .as_deref(),
            Some("Orbit refused: v^2/r 8.0, limit 2.5 m/s^2")
        );
    }
}
