//! Follow Me (PX4's AUTO.FOLLOW_TARGET): the point the vehicle keeps relative to a moving
//! target whose position comes in FOLLOW_TARGET messages (MAVSDK's FollowMe sends one a
//! second), with PX4's parameters:
//!
//! - `FLW_TGT_HT`: the height, m, above home (`FLW_TGT_ALT_M` 0) or above the target (2);
//! - `FLW_TGT_DST`: the horizontal distance to the target, m;
//! - `FLW_TGT_FA`: where, in degrees from the target's course (180 behind, 90 to its right
//!   (clockwise seen from above), 0 in front);
//! - `FLW_TGT_RS`: responsiveness 0..1, the weight the last estimate keeps against each new
//!   sample (0: every sample taken as it is) [E: PX4's target estimator is a filter of its
//!   own; this one is first order per sample];
//! - `FLW_TGT_MAX_VEL`: the vehicle's speed limit while following, m/s.
//!
//! Between samples the target is carried on at its velocity (at most [`MAX_EXTRAPOLATION_S`]);
//! a target older than [`TARGET_TIMEOUT_S`] is lost. The course is the target's velocity's
//! when it moves faster than [`MOVING_M_S`], else the last one. NED, metres, seconds.

/// A sample older than this is lost: the vehicle holds where it is, s.
pub const TARGET_TIMEOUT_S: f64 = 3.0;
/// A target is carried on at its velocity for at most this long after its sample, s.
pub const MAX_EXTRAPOLATION_S: f64 = 1.5;
/// Below this speed the target's course is not updated, m/s.
pub const MOVING_M_S: f64 = 0.3;

/// Where to follow from (FLW_TGT_HT, _DST, _FA, _ALT_M in SI units; FLW_TGT_RS weighs the
/// samples, [`Target::sample`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowSettings {
    /// Height, m (above home, or above the target when `track_target_altitude`).
    pub height_m: f64,
    /// Horizontal distance to the target, m.
    pub distance_m: f64,
    /// Angle from the target's course, rad (π = behind).
    pub angle_rad: f64,
    /// The height is above the target's altitude (FLW_TGT_ALT_M 2), not above home.
    pub track_target_altitude: bool,
}

/// The target as estimated from its samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Position, NED, m (z: the target's altitude, down).
    pub pos_ned_m: [f64; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// Simulated time of the last sample, s.
    pub sampled_s: f64,
    /// The last sample's position as it came, NED, m (velocities are differenced from
    /// it when the samples carry none).
    pub raw_ned_m: [f64; 3],
    /// Course, rad from north (None until the target has moved).
    pub course_rad: Option<f64>,
}

impl Target {
    /// Take a sample at `now_s`, filtered with `responsiveness` against the estimate
    /// carried to now (the first sample is taken as it is). A non-finite sample is ignored.
    /// A sample without a velocity (NaN: MAVSDK's FollowMe sends positions only) gets the
    /// one between it and the previous sample.
    pub fn sample(
        previous: Option<Target>,
        pos_ned_m: [f64; 3],
        vel_ned_m_s: [f64; 3],
        now_s: f64,
        responsiveness: f64,
    ) -> Option<Target> {
        if pos_ned_m[..2].iter().any(|v| !v.is_finite()) {
            return previous;
        }
        let live = previous.filter(|p| now_s - p.sampled_s <= TARGET_TIMEOUT_S);
        let vel = [0, 1, 2].map(|i| {
            if vel_ned_m_s[i].is_finite() {
                return vel_ned_m_s[i];
            }
            match live {
                Some(p) if now_s > p.sampled_s && pos_ned_m[i].is_finite() => {
                    (pos_ned_m[i] - p.raw_ned_m[i]) / (now_s - p.sampled_s)
                }
                _ => 0.0,
            }
        });
        let vel = vel.map(|v| if v.is_finite() { v } else { 0.0 });
        let k = responsiveness.clamp(0.0, 0.95);
        let (pos, vel, course) = match live {
            Some(p) => {
                let carried = p.position_at(now_s);
                let mix = |a: f64, b: f64| {
                    if b.is_finite() {
                        k * a + (1.0 - k) * b
                    } else {
                        a
                    }
                };
                (
                    [0, 1, 2].map(|i| mix(carried[i], pos_ned_m[i])),
                    [0, 1, 2].map(|i| mix(p.vel_ned_m_s[i], vel[i])),
                    p.course_rad,
                )
            }
            _ => (pos_ned_m, vel, None),
        };
        let course = if vel[0].hypot(vel[1]) > MOVING_M_S {
            Some(vel[1].atan2(vel[0]))
        } else {
            course
        };
        Some(Target {
            pos_ned_m: pos,
            vel_ned_m_s: vel,
            sampled_s: now_s,
            raw_ned_m: pos_ned_m,
            course_rad: course,
        })
    }

    /// Where the target is at `now_s`: carried on at its velocity for at most
    /// [`MAX_EXTRAPOLATION_S`].
    pub fn position_at(&self, now_s: f64) -> [f64; 3] {
        let dt = (now_s - self.sampled_s).clamp(0.0, MAX_EXTRAPOLATION_S);
        [0, 1, 2].map(|i| self.pos_ned_m[i] + self.vel_ned_m_s[i] * dt)
    }

    /// True when the last sample is older than [`TARGET_TIMEOUT_S`] at `now_s`.
    pub fn is_lost(&self, now_s: f64) -> bool {
        now_s - self.sampled_s > TARGET_TIMEOUT_S
    }
}

/// The point to hold at `now_s` (NED, m), `home_down_m` being home's z: `distance_m` from
/// the target at `angle_rad` from its course (from north before it has moved).
pub fn follow_point(
    target: &Target,
    settings: &FollowSettings,
    now_s: f64,
    home_down_m: f64,
) -> [f64; 3] {
    let t = target.position_at(now_s);
    let course = target.course_rad.unwrap_or(0.0);
    let bearing = course + settings.angle_rad;
    let down = if settings.track_target_altitude && t[2].is_finite() {
        t[2] - settings.height_m
    } else {
        home_down_m - settings.height_m
    };
    [
        t[0] + settings.distance_m * bearing.cos(),
        t[1] + settings.distance_m * bearing.sin(),
        down,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const BEHIND: FollowSettings = FollowSettings {
        height_m: 8.0,
        distance_m: 3.0,
        angle_rad: PI,
        track_target_altitude: false,
    };

    #[test]
    fn the_point_is_behind_a_moving_target_at_the_distance_and_height() {
        let t = Target::sample(None, [10.0, 0.0, 0.0], [0.0, 1.0, 0.0], 5.0, 0.0).unwrap();
        // Moving east: behind is west.
        let p = follow_point(&t, &BEHIND, 5.0, 0.0);
        assert!(
            (p[0] - 10.0).abs() < 1e-9 && (p[1] + 3.0).abs() < 1e-9,
            "{p:?}"
        );
        assert_eq!(p[2], -8.0);
        // Carried on at its velocity between samples, at most 1.5 s.
        let later = follow_point(&t, &BEHIND, 5.5, 0.0);
        assert!((later[1] + 2.5).abs() < 1e-9, "{later:?}");
        let much_later = follow_point(&t, &BEHIND, 9.0, 0.0);
        assert!((much_later[1] + 1.5).abs() < 1e-9, "{much_later:?}");
        assert!(!t.is_lost(8.0) && t.is_lost(8.1));
        // 90°: to the right of the course (south of an eastbound target).
        let right = FollowSettings {
            angle_rad: PI / 2.0,
            ..BEHIND
        };
        let p = follow_point(&t, &right, 5.0, 0.0);
        assert!((p[0] - 7.0).abs() < 1e-9, "{p:?}");
    }

    #[test]
    fn responsiveness_weighs_the_estimate_against_each_sample_and_a_stop_keeps_the_course() {
        let first = Target::sample(None, [0.0; 3], [1.0, 0.0, 0.0], 0.0, 0.5).unwrap();
        // The estimate carried to 1 s is at 1 m; the sample says 3 m: halfway.
        let second = Target::sample(Some(first), [3.0, 0.0, 0.0], [0.0; 3], 1.0, 0.5).unwrap();
        assert!((second.pos_ned_m[0] - 2.0).abs() < 1e-9);
        // Slowed to 0.5 m/s (above the moving threshold): course still north.
        assert_eq!(second.course_rad, Some(0.0));
        let stopped = Target::sample(Some(second), [2.0, 0.0, 0.0], [0.0; 3], 2.0, 0.0).unwrap();
        assert_eq!(
            stopped.course_rad,
            Some(0.0),
            "a stopped target keeps its course"
        );
        // Positions only: the velocity is differenced (1 m east in 2 s), the course east.
        let a = Target::sample(None, [0.0; 3], [f64::NAN; 3], 0.0, 0.0).unwrap();
        let b = Target::sample(Some(a), [0.0, 1.0, 0.0], [f64::NAN; 3], 2.0, 0.0).unwrap();
        assert!((b.vel_ned_m_s[1] - 0.5).abs() < 1e-12);
        assert!((b.course_rad.unwrap() - PI / 2.0).abs() < 1e-12);
        // A NaN sample changes nothing.
        let nan = Target::sample(Some(stopped), [f64::NAN, 0.0, 0.0], [0.0; 3], 3.0, 0.0);
        assert_eq!(nan, Some(stopped));
    }
}
