//! A speed profile for fast legs: a reference point that runs to a goal at no more than a
//! speed, speeding up and braking at no more than an acceleration, and gives the position
//! loop its velocity and acceleration as feed-forward.
//!
//! The paper's waypoint follower (§6.3) puts the reference 0.2 m ahead of the vehicle and
//! no more; the position loop, with no velocity to follow, then settles at the speed where
//! its proportional pull on 0.2 m balances its damping (k̂p/k̂d·0.2 ≈ 0.5 m/s with the Parrot
//! gains). A leg asked faster than that (`guidance.follower_max_speed_m_s`) is flown on this
//! profile instead, the way PX4's auto modes fly a leg on a trajectory towards the next
//! waypoint (FlightTaskAuto): the point moves straight to the goal, horizontally and
//! vertically each within its own limits, and brakes so that it stops on the goal. [E]
//!
//! Pure and clock-free: [`SpeedProfile::step`] takes the point's last state and `dt`.

use nalgebra::Vector3;

/// Limits of a profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileLimits {
    /// Horizontal speed, m/s.
    pub speed_h_m_s: f64,
    /// Vertical speed, m/s.
    pub speed_v_m_s: f64,
    /// Horizontal acceleration and braking, m/s².
    pub accel_h_m_s2: f64,
    /// Vertical acceleration and braking, m/s².
    pub accel_v_m_s2: f64,
}

/// One step of the profile: where the point is, and its velocity and acceleration (NED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfilePoint {
    /// Position, NED, m.
    pub pos_ned_m: [f64; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// Acceleration over the step, NED, m/s².
    pub acc_ned_m_s2: [f64; 3],
}

/// The profile's stepping rule.
pub struct SpeedProfile;

/// Speed that still stops within `dist_m` at `accel` (m/s), never above `max`.
fn braking_speed(dist_m: f64, accel: f64, max: f64) -> f64 {
    (2.0 * accel * dist_m.max(0.0)).sqrt().min(max)
}

impl SpeedProfile {
    /// Move the point from `pos_ned_m` (velocity `vel_ned_m_s`) towards `goal_ned_m` for
    /// `dt_s`. The point reaches the goal exactly and stops there.
    pub fn step(
        pos_ned_m: [f64; 3],
        vel_ned_m_s: [f64; 3],
        goal_ned_m: [f64; 3],
        limits: ProfileLimits,
        dt_s: f64,
    ) -> ProfilePoint {
        let p = Vector3::from(pos_ned_m);
        let v = Vector3::from(vel_ned_m_s);
        let to_goal = Vector3::from(goal_ned_m) - p;
        let usable = dt_s.is_finite() && dt_s > 0.0 && to_goal.iter().all(|c| c.is_finite());
        if !usable {
            return ProfilePoint {
                pos_ned_m,
                vel_ned_m_s,
                acc_ned_m_s2: [0.0; 3],
            };
        }
        // Horizontal: aim the velocity at the goal with the braking speed of what is left.
        let h = Vector3::new(to_goal.x, to_goal.y, 0.0);
        let dist_h = h.norm();
        let want_h = if dist_h > 1e-9 {
            h / dist_h * braking_speed(dist_h, limits.accel_h_m_s2, limits.speed_h_m_s)
        } else {
            Vector3::zeros()
        };
        let dv_h = Vector3::new(want_h.x - v.x, want_h.y - v.y, 0.0);
        let max_dv_h = limits.accel_h_m_s2 * dt_s;
        let dv_h = if dv_h.norm() > max_dv_h {
            dv_h * (max_dv_h / dv_h.norm())
        } else {
            dv_h
        };
        // Vertical: the same in one dimension.
        let dist_v = to_goal.z.abs();
        let want_v =
            to_goal.z.signum() * braking_speed(dist_v, limits.accel_v_m_s2, limits.speed_v_m_s);
        let max_dv_v = limits.accel_v_m_s2 * dt_s;
        let dv_v = (want_v - v.z).clamp(-max_dv_v, max_dv_v);

        let mut v_next = Vector3::new(v.x + dv_h.x, v.y + dv_h.y, v.z + dv_v);
        let mut p_next = p + v_next * dt_s;
        // Within a step of the goal (or past it): on it, at rest.
        let step_h = Vector3::new(v_next.x, v_next.y, 0.0).norm() * dt_s;
        if dist_h <= step_h.max(1e-6) {
            p_next.x = goal_ned_m[0];
            p_next.y = goal_ned_m[1];
            v_next.x = 0.0;
            v_next.y = 0.0;
        }
        if dist_v <= (v_next.z.abs() * dt_s).max(1e-6) {
            p_next.z = goal_ned_m[2];
            v_next.z = 0.0;
        }
        let acc = (v_next - v) / dt_s;
        ProfilePoint {
            pos_ned_m: p_next.into(),
            vel_ned_m_s: v_next.into(),
            acc_ned_m_s2: acc.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: ProfileLimits = ProfileLimits {
        speed_h_m_s: 5.0,
        speed_v_m_s: 1.0,
        accel_h_m_s2: 2.0,
        accel_v_m_s2: 1.0,
    };

    /// Run from the origin at rest to `goal`; returns the points.
    fn run(goal: [f64; 3]) -> Vec<ProfilePoint> {
        let mut p = [0.0; 3];
        let mut v = [0.0; 3];
        let mut out = Vec::new();
        for _ in 0..20_000 {
            let s = SpeedProfile::step(p, v, goal, LIMITS, 0.005);
            p = s.pos_ned_m;
            v = s.vel_ned_m_s;
            out.push(s);
            if p == goal && v == [0.0; 3] {
                break;
            }
        }
        out
    }

    #[test]
    fn a_30_m_leg_cruises_at_5_m_s_and_stops_on_the_goal_within_the_limits() {
        let pts = run([30.0, 0.0, 0.0]);
        let last = pts.last().unwrap();
        assert_eq!(last.pos_ned_m, [30.0, 0.0, 0.0]);
        assert_eq!(last.vel_ned_m_s, [0.0; 3]);
        let top = pts.iter().map(|p| p.vel_ned_m_s[0]).fold(0.0, f64::max);
        assert!((top - 5.0).abs() < 1e-9, "top speed {top}");
        // 2.5 s up, 3.5 s at 5 m/s, 2.5 s down: 8.5 s (the last steps snap onto the goal: 8.4 s).
        let t = pts.len() as f64 * 0.005;
        assert!((t - 8.5).abs() < 0.15, "took {t} s");
        // Acceleration within its limit except the last step onto the goal.
        for p in &pts[..pts.len() - 1] {
            assert!(p.acc_ned_m_s2[0].abs() <= 2.0 + 1e-9, "{p:?}");
        }
        // It never passes the goal.
        assert!(pts.iter().all(|p| p.pos_ned_m[0] <= 30.0));
    }

    #[test]
    fn the_vertical_runs_on_its_own_limits_and_a_short_hop_never_reaches_cruise() {
        let pts = run([1.0, 1.0, -2.0]);
        let last = pts.last().unwrap();
        assert_eq!(last.pos_ned_m, [1.0, 1.0, -2.0]);
        assert!(pts.iter().all(|p| p.vel_ned_m_s[2].abs() <= 1.0 + 1e-12));
        let top_h = pts
            .iter()
            .map(|p| p.vel_ned_m_s[0].hypot(p.vel_ned_m_s[1]))
            .fold(0.0, f64::max);
        // 1.41 m at 2 m/s²: the braking speed peaks near sqrt(2·2·0.71) = 1.7 m/s.
        assert!(top_h < 1.8, "{top_h}");
    }

    #[test]
    fn a_bad_step_leaves_the_point_where_it_is() {
        let s = SpeedProfile::step([1.0; 3], [0.5; 3], [f64::NAN, 0.0, 0.0], LIMITS, 0.005);
        assert_eq!((s.pos_ned_m, s.vel_ned_m_s), ([1.0; 3], [0.5; 3]));
        let s = SpeedProfile::step([1.0; 3], [0.5; 3], [2.0; 3], LIMITS, 0.0);
        assert_eq!(s.pos_ned_m, [1.0; 3]);
    }
}
