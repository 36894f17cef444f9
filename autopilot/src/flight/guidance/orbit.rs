//! UAV Orbit Follower (`spec/control.md` §6.2): a lookahead point on a horizontal circle.
//!
//! Each step the follower intersects the circle of radius R about the centre with the circle
//! of radius L (the lookahead distance) about the vehicle, and returns the intersection that
//! lies ahead in the commanded direction. Far from the circle (farther than L from it) it
//! returns the nearest point of the circle instead. It also counts the turns flown.
//!
//! Frame: NED. "Clockwise seen from above" is the direction in which the bearing
//! `atan2(y_east, x_north)` from the centre increases (north → east → south → west). The
//! cross-product rule of step 6 (`X(I) > 0` for clockwise) already flies clockwise in NED,
//! because NED's (x, y) axes, seen from above, turn clockwise from x to y; no sign change was
//! needed. The test `a_clockwise_orbit_flies_north_east_south_west` checks it.

use std::f64::consts::TAU;

use super::{sub2, sub2h, wrap_pi};
use crate::flight::guidance::GuidanceConfig;

/// Below this horizontal distance from the centre, m, the vehicle counts as on the centre
/// (step 2; the spec's generated code uses ~1e-300, any sub-micrometre value behaves alike).
const AT_CENTRE_M: f64 = 1e-9;

/// Direction of the orbit (§6.2 TurnDirection).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TurnDirection {
    /// +1 of §6.2: clockwise seen from above (the bearing from the centre increases).
    #[default]
    Clockwise,
    /// −1 of §6.2: counter-clockwise seen from above.
    CounterClockwise,
    /// 0 of §6.2: pick the direction closest to the current course on entering the orbit.
    Auto,
}

impl TurnDirection {
    /// The §6.2 number: +1 clockwise, −1 counter-clockwise, 0 automatic.
    pub fn sign(self) -> i8 {
        match self {
            Self::Clockwise => 1,
            Self::CounterClockwise => -1,
            Self::Auto => 0,
        }
    }
}

/// One step of the orbit follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitOutput {
    /// Lookahead point, NED m (its z is the centre's z).
    pub lookahead_ned: [f64; 3],
    /// Desired course over ground, rad from north (towards the lookahead point).
    pub course_rad: f64,
    /// Desired yaw, rad from north: facing the centre on the circle (multirotor), the course
    /// otherwise.
    pub yaw_rad: f64,
    /// The radius asked for was ≤ the minimum orbit radius and was raised to it (OrbitRadiusFlag).
    pub radius_clamped: bool,
    /// The lookahead distance asked for was below the minimum and was raised to it
    /// (LookaheadDistFlag).
    pub lookahead_clamped: bool,
    /// Horizontal distance from the (clamped) circle, m.
    pub cross_track_m: f64,
    /// Turns flown since the orbit started (NumTurns), positive in the direction flown.
    pub turns: f64,
}

/// The trim of a flown orbit ([E], our addition to §6.2; gains in `[guidance]`).
///
/// The follower's lookahead point chases the vehicle round the circle, so the vehicle flies
/// a steady circle that is off by the chord geometry (inwards, √(R² − L²)) and by the error
/// its position loop needs for the centripetal acceleration (outwards). An integral of the
/// radius error trims the lookahead point's radius until the flown radius is R. The same
/// error along the radial direction, integrated, is where the flown circle's centre lies
/// off the commanded one (a steady force, e.g. a small attitude-estimate bias): the circle
/// is shifted back by it. Both integrals are bounded by ±R/2.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OrbitTrim {
    /// Radius correction, m.
    radius_m: f64,
    /// Centre correction, north and east, m.
    center_ne_m: [f64; 2],
}

impl OrbitTrim {
    /// Forget the corrections (a new orbit).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Integrate this step's radius error: the vehicle at `pos_ned` (m) on the orbit of
    /// `radius_m` (m) about `center_ned` (m); gains in 1/s, `dt_s` in s. Only while the
    /// vehicle is within R/2 of the circle.
    pub fn update(
        &mut self,
        pos_ned: [f64; 3],
        center_ned: [f64; 3],
        radius_m: f64,
        radius_gain_1_s: f64,
        center_gain_1_s: f64,
        dt_s: f64,
    ) {
        let dn = pos_ned[0] - center_ned[0];
        let de = pos_ned[1] - center_ned[1];
        let d = dn.hypot(de);
        let limit = 0.5 * radius_m;
        if (d - radius_m).abs() < 0.5 * radius_m && d > 1e-6 {
            let k = radius_gain_1_s * (d - radius_m) * dt_s;
            self.radius_m = (self.radius_m + k).clamp(-limit, limit);
            let kc = center_gain_1_s * (d - radius_m) * dt_s;
            self.center_ne_m[0] = (self.center_ne_m[0] + kc * dn / d).clamp(-limit, limit);
            self.center_ne_m[1] = (self.center_ne_m[1] + kc * de / d).clamp(-limit, limit);
        }
    }

    /// The follower's lookahead point (NED, m) moved radially by the radius trim and back
    /// by the centre trim (the follower keeps R, so its turn count is not reset).
    pub fn apply(&self, lookahead_ned: [f64; 3], center_ned: [f64; 3], radius_m: f64) -> [f64; 3] {
        let scale = (radius_m - self.radius_m) / radius_m;
        [
            center_ned[0] + (lookahead_ned[0] - center_ned[0]) * scale - self.center_ne_m[0],
            center_ned[1] + (lookahead_ned[1] - center_ned[1]) * scale - self.center_ne_m[1],
            lookahead_ned[2],
        ]
    }
}

/// The orbit follower's state between steps (§6.2).
#[derive(Debug, Clone, PartialEq)]
pub struct OrbitFollower {
    min_orbit_radius_m: f64,
    min_lookahead_m: f64,
    /// Centre and clamped radius of the orbit being flown (step 3), NED m and m.
    orbit: Option<([f64; 3], f64)>,
    /// Horizontal position at the previous step-6 call, for the turn counter, NED m.
    prev_xy: Option<[f64; 2]>,
    /// NumTurns.
    turns: f64,
    /// SelectTurnDir: the automatic direction has not been picked yet.
    select_turn_dir: bool,
    /// The direction picked in automatic mode (+1 or −1).
    auto_dir: i8,
}

impl OrbitFollower {
    /// A follower with MinOrbitRadius `min_orbit_radius_m` (m; keep it ≤ the radius flown,
    /// see §6.2's trap) and MinLookaheadDistance `min_lookahead_m` (m).
    pub fn new(min_orbit_radius_m: f64, min_lookahead_m: f64) -> Self {
        Self {
            min_orbit_radius_m,
            min_lookahead_m,
            orbit: None,
            prev_xy: None,
            turns: 0.0,
            select_turn_dir: true,
            auto_dir: 1,
        }
    }

    /// A follower with the minima of the `[guidance]` settings.
    pub fn from_config(cfg: &GuidanceConfig) -> Self {
        Self::new(cfg.min_orbit_radius_m, cfg.min_lookahead_m)
    }

    /// One step. `pos_ned`: vehicle position, NED m. `course_rad`: course over ground
    /// `atan2(v_e, v_n)`, rad. `center_ned`: orbit centre, NED m. `radius_m`: orbit radius, m.
    /// `turn`: direction. `lookahead_m`: lookahead distance, m.
    pub fn update(
        &mut self,
        pos_ned: [f64; 3],
        course_rad: f64,
        center_ned: [f64; 3],
        radius_m: f64,
        turn: TurnDirection,
        lookahead_m: f64,
    ) -> OrbitOutput {
        // Step 1: clamp the radius (≤ min → min, flagged) and the lookahead (< min → min).
        let (radius, radius_clamped) = if radius_m <= self.min_orbit_radius_m {
            (self.min_orbit_radius_m, true)
        } else {
            (radius_m, false)
        };
        let (mut lookahead, lookahead_clamped) = if lookahead_m < self.min_lookahead_m {
            (self.min_lookahead_m, true)
        } else {
            (lookahead_m, false)
        };

        // Step 2: on the centre every direction is as good: head out along the course.
        let v = sub2(pos_ned, center_ned);
        let d = v[0].hypot(v[1]);
        if d < AT_CENTRE_M {
            let (s, c) = course_rad.sin_cos();
            return OrbitOutput {
                lookahead_ned: [
                    pos_ned[0] + radius * c,
                    pos_ned[1] + radius * s,
                    center_ned[2],
                ],
                course_rad,
                yaw_rad: course_rad,
                radius_clamped,
                lookahead_clamped,
                cross_track_m: radius,
                turns: self.turns,
            };
        }

        // Step 3: a new centre or radius is a new orbit. (Also forgetting the previous
        // position, which the spec does not say: the first turn-count increment of the new
        // orbit would otherwise measure the angle about the new centre of a step taken on
        // the old orbit.)
        if self.orbit != Some((center_ned, radius)) {
            self.orbit = Some((center_ned, radius));
            self.turns = 0.0;
            self.prev_xy = None;
            self.select_turn_dir = true;
        }

        // Step 4: a lookahead circle at least as big as the orbit would not cut it twice.
        if lookahead >= radius {
            lookahead = 0.9 * radius;
        }

        // Step 5: the lookahead circle does not cut the orbit: aim at its nearest point.
        let tol = 5.0 * f64::EPSILON * (radius + lookahead);
        let (lookahead_xy, course, yaw) =
            if d >= radius + lookahead - tol || d <= radius - lookahead + tol {
                let lp = [
                    center_ned[0] + radius * v[0] / d,
                    center_ned[1] + radius * v[1] / d,
                ];
                let course = (lp[1] - pos_ned[1]).atan2(lp[0] - pos_ned[0]);
                (lp, course, course)
            } else {
                self.intersect(pos_ned, course_rad, center_ned, d, radius, lookahead, turn)
            };

        // Step 7.
        OrbitOutput {
            lookahead_ned: [lookahead_xy[0], lookahead_xy[1], center_ned[2]],
            course_rad: course,
            yaw_rad: yaw,
            radius_clamped,
            lookahead_clamped,
            cross_track_m: (d - radius).abs(),
            turns: self.turns,
        }
    }

    /// Step 6: the two circles cut; pick the point ahead and count the turn. Returns the
    /// lookahead point (x, y), the course and the yaw.
    #[allow(clippy::too_many_arguments)]
    fn intersect(
        &mut self,
        pos_ned: [f64; 3],
        course_rad: f64,
        center_ned: [f64; 3],
        d: f64,
        radius: f64,
        lookahead: f64,
        turn: TurnDirection,
    ) -> ([f64; 2], f64, f64) {
        let p = [pos_ned[0], pos_ned[1]];
        let c = [center_ned[0], center_ned[1]];
        let prev = *self.prev_xy.get_or_insert(p);

        // Step 6: the chord between the two intersection points crosses the line p→c at P2, a from p.
        let a = (lookahead * lookahead - radius * radius + d * d) / (2.0 * d);
        let h = (lookahead * lookahead - a * a).max(0.0).sqrt();
        let to_c = [(c[0] - p[0]) / d, (c[1] - p[1]) / d];
        let p2 = [p[0] + a * to_c[0], p[1] + a * to_c[1]];
        let i1 = [p2[0] - h * to_c[1], p2[1] + h * to_c[0]];
        let i2 = [p2[0] + h * to_c[1], p2[1] - h * to_c[0]];

        // Step 6, turn: as commanded, or the one picked earlier in automatic mode.
        let mut dir = turn.sign();
        if dir == 0 && !self.select_turn_dir {
            dir = self.auto_dir;
        }

        // Step 6, NumTurns: the angle swept about the centre since the last step, positive in the
        // direction flown (for clockwise in NED, u × w > 0 when the bearing increases).
        let (mut u, mut w) = (sub2h(prev, c), sub2h(p, c));
        if dir < 0 {
            std::mem::swap(&mut u, &mut w);
        }
        let (nu, nw) = (u[0].hypot(u[1]), w[0].hypot(w[1]));
        if nu > 0.0 && nw > 0.0 {
            let (u, w) = ([u[0] / nu, u[1] / nu], [w[0] / nw, w[1] / nw]);
            let cross = u[0] * w[1] - u[1] * w[0];
            let dotp = u[0] * w[0] + u[1] * w[1];
            self.turns += cross.atan2(dotp) / TAU;
        }
        self.prev_xy = Some(p);

        // Step 6, X(I) = (I − p) × (c − p): positive when I lies clockwise (in NED) of the centre
        // seen from p, i.e. ahead on a clockwise orbit.
        let side = |i: [f64; 2]| (i[0] - p[0]) * (c[1] - p[1]) - (i[1] - p[1]) * (c[0] - p[0]);
        let lp = match dir {
            1 => {
                if side(i1) > 0.0 {
                    i1
                } else {
                    i2
                }
            }
            -1 => {
                if side(i1) < 0.0 {
                    i1
                } else {
                    i2
                }
            }
            _ => {
                // Step 6, turn = 0: the intersection whose bearing from p is closest to the course.
                let off =
                    |i: [f64; 2]| wrap_pi((i[1] - p[1]).atan2(i[0] - p[0]) - course_rad).abs();
                let lp = if off(i1) <= off(i2) { i1 } else { i2 };
                self.auto_dir = if side(lp) > 0.0 { 1 } else { -1 };
                self.select_turn_dir = false;
                lp
            }
        };
        // Step 6: course to LP; the multirotor's yaw faces the centre.
        let course = (lp[1] - p[1]).atan2(lp[0] - p[0]);
        let yaw = (c[1] - p[1]).atan2(c[0] - p[0]);
        (lp, course, yaw)
    }

    /// Zero the turn counter (ResetNumTurns).
    pub fn reset_turns(&mut self) {
        self.turns = 0.0;
    }

    /// Turns flown since the orbit started or the counter was reset (NumTurns), positive in
    /// the direction flown.
    pub fn turns(&self) -> f64 {
        self.turns
    }
}
