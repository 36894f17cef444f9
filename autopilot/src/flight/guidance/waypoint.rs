//! UAV Waypoint Follower (`spec/control.md` §6.3): a lookahead point on the current leg.
//!
//! The follower flies the legs of a waypoint list in order. Each step it looks for the point
//! of the current leg S→E at the lookahead distance L from the vehicle (the farther of the
//! two, so it is ahead), and moves on to the next leg when the vehicle comes within the
//! transition radius of E or passes the plane through E square to the leg. On the last leg
//! the line is followed beyond E and the follower reports `finished` (§6.3 Status); a caller
//! then commands the final point itself.
//!
//! All in NED, in 3-D: distances and the lookahead point include z.

use crate::flight::guidance::GuidanceConfig;
use nalgebra::Vector3;

/// Consecutive waypoints closer than this, m, are one waypoint (step 1). Waypoints that come
/// from MAVLink's 1e-7° integers are at least a centimetre apart when they differ.
const DUPLICATE_M: f64 = 1e-6;
/// Step 2: a single waypoint counts as reached this close, m (the spec's 1.49e-8).
const REACHED_SINGLE_M: f64 = 1.49e-8;
/// Step 6: a lookahead distance within this much of the distance to the path, m, is grown
/// (it would cut the path in at most one point).
const LOOKAHEAD_MARGIN_M: f64 = 1e-12;
/// Step 6: LookaheadFactor, the growth of a too-short lookahead distance.
const LOOKAHEAD_FACTOR: f64 = 1.01;
/// Below this horizontal distance to the lookahead point, m (a vertical leg), the course is
/// the current course.
const VERTICAL_M: f64 = 1e-9;

/// One step of the waypoint follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaypointOutput {
    /// Lookahead point, NED m.
    pub lookahead_ned: [f64; 3],
    /// Desired course over ground, rad from north (towards the lookahead point).
    pub course_rad: f64,
    /// Desired yaw, rad from north (the course: no yaw column is taken).
    pub yaw_rad: f64,
    /// The lookahead distance asked for was below the minimum and was raised to it.
    pub lookahead_clamped: bool,
    /// Distance from the current leg (from the line through it on the last leg), m.
    pub cross_track_m: f64,
    /// On the last leg and past its end, or no waypoints at all (§6.3 Status = 1). Not
    /// latched: latch it in the caller.
    pub finished: bool,
    /// 0-based index, in the caller's list, of the waypoint flown towards (E). Of a run of
    /// duplicates the first is named.
    pub target_index: usize,
}

/// The waypoint follower's state between steps (§6.3).
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointFollower {
    transition_radius_m: f64,
    min_lookahead_m: f64,
    /// The list last given, to see it change (step 1); `None` before the first call.
    given: Option<Vec<[f64; 3]>>,
    /// The path flown: the list without consecutive duplicates, with the position at the
    /// time the list was given prepended to a single waypoint (step 2), NED m.
    path: Vec<[f64; 3]>,
    /// For each point of `path`, its index in the caller's list.
    given_index: Vec<usize>,
    /// Number of distinct waypoints the caller gave (the spec's n).
    n: usize,
    /// 0-based index in `path` of the start S of the current leg (the spec's i − 1).
    leg: usize,
}

impl WaypointFollower {
    /// A follower with TransitionRadius `transition_radius_m` (m) and MinLookaheadDistance
    /// `min_lookahead_m` (m).
    pub fn new(transition_radius_m: f64, min_lookahead_m: f64) -> Self {
        Self {
            transition_radius_m,
            min_lookahead_m,
            given: None,
            path: Vec::new(),
            given_index: Vec::new(),
            n: 0,
            leg: 0,
        }
    }

    /// A follower with the transition radius and minimum lookahead of the `[guidance]`
    /// settings.
    pub fn from_config(cfg: &GuidanceConfig) -> Self {
        Self::new(cfg.transition_radius_m, cfg.min_lookahead_m)
    }

    /// Forget the list and start again from its first leg at the next call.
    pub fn reset(&mut self) {
        self.given = None;
        self.path.clear();
        self.given_index.clear();
        self.n = 0;
        self.leg = 0;
    }

    /// One step. `pos_ned`: vehicle position, NED m. `course_rad`: course over ground
    /// `atan2(v_e, v_n)`, rad. `waypoints`: NED m, in order. `lookahead_m`: lookahead
    /// distance, m.
    pub fn update(
        &mut self,
        pos_ned: [f64; 3],
        course_rad: f64,
        waypoints: &[[f64; 3]],
        lookahead_m: f64,
    ) -> WaypointOutput {
        // Step 1: saturate L; a new list starts again at its first leg.
        let (mut lookahead, lookahead_clamped) = if lookahead_m < self.min_lookahead_m {
            (self.min_lookahead_m, true)
        } else {
            (lookahead_m, false)
        };
        if self.given.as_deref() != Some(waypoints) {
            self.load(pos_ned, waypoints);
        }

        // Step 2: nothing to fly; or one waypoint, flown from where the vehicle was when
        // the list was given (the spec latches that pose at the first call instead).
        if self.n == 0 {
            return WaypointOutput {
                lookahead_ned: pos_ned,
                course_rad,
                yaw_rad: course_rad,
                lookahead_clamped,
                cross_track_m: 0.0,
                finished: true,
                target_index: 0,
            };
        }
        let mut finished = false;
        if self.n == 1 {
            let wp = self.path[self.path.len() - 1];
            let to_wp = (v(pos_ned) - v(wp)).norm();
            finished = to_wp < REACHED_SINGLE_M;
            if self.path.len() < 2 {
                // The vehicle was on the waypoint when it was given: there is no leg.
                let course = horizontal_course(pos_ned, wp, course_rad);
                return WaypointOutput {
                    lookahead_ned: wp,
                    course_rad: course,
                    yaw_rad: course,
                    lookahead_clamped,
                    cross_track_m: to_wp,
                    finished: to_wp <= self.transition_radius_m,
                    target_index: 0,
                };
            }
        }

        // Step 3: past the last waypoint, keep flying the last leg.
        let count = self.path.len();
        let mut last = false;
        if self.leg + 1 >= count {
            last = true;
            self.leg = count - 2;
        }
        let (mut s, mut e) = (self.path[self.leg], self.path[self.leg + 1]);

        // Step 4: within the transition radius of E, or beyond the plane through E square to
        // the leg: the next leg (one per step), checked as in step 3.
        let p_e = v(pos_ned) - v(e);
        if p_e.norm() <= self.transition_radius_m || (v(e) - v(s)).dot(&p_e) >= 0.0 {
            self.leg += 1;
            if self.leg + 1 >= count {
                last = true;
                self.leg = count - 2;
            }
            s = self.path[self.leg];
            e = self.path[self.leg + 1];
        }

        // Step 5: distance to the leg (to its line on the last leg).
        let se = v(e) - v(s);
        let ps = v(pos_ned) - v(s);
        let se2 = se.dot(&se);
        let lambda = ps.dot(&se) / se2;
        let to_line = (ps - se * lambda).norm();
        let dist = if last {
            to_line
        } else if lambda < 0.0 {
            ps.norm()
        } else if lambda > 1.0 {
            (v(pos_ned) - v(e)).norm()
        } else {
            to_line
        };

        // Step 6: a lookahead circle that does not reach the path is grown until it does.
        if lookahead <= dist + LOOKAHEAD_MARGIN_M {
            lookahead = LOOKAHEAD_FACTOR * dist;
        }

        // Step 7: LP = S + t·(E − S), t the larger root of |S + t(E − S) − p|² = L².
        let b = se.dot(&ps);
        let c = ps.dot(&ps) - lookahead * lookahead;
        let t = (b + (b * b - se2 * c).max(0.0).sqrt()) / se2;
        let lp = [s[0] + t * se[0], s[1] + t * se[1], s[2] + t * se[2]];

        // Steps 8 and 9.
        let course = horizontal_course(pos_ned, lp, course_rad);
        WaypointOutput {
            lookahead_ned: lp,
            course_rad: course,
            yaw_rad: course,
            lookahead_clamped,
            cross_track_m: dist,
            finished: finished || last,
            target_index: self.given_index[self.leg + 1],
        }
    }

    /// Step 1 on a new list: drop consecutive duplicates, prepend the current position to a
    /// single waypoint (step 2), and start at the first leg.
    fn load(&mut self, pos_ned: [f64; 3], waypoints: &[[f64; 3]]) {
        self.given = Some(waypoints.to_vec());
        self.path.clear();
        self.given_index.clear();
        for (k, wp) in waypoints.iter().enumerate() {
            let same = self
                .path
                .last()
                .is_some_and(|prev| (v(*wp) - v(*prev)).norm() <= DUPLICATE_M);
            if !same {
                self.path.push(*wp);
                self.given_index.push(k);
            }
        }
        self.n = self.path.len();
        if self.n == 1 && (v(pos_ned) - v(self.path[0])).norm() > DUPLICATE_M {
            self.path.insert(0, pos_ned);
            self.given_index.insert(0, 0);
        }
        self.leg = 0;
    }
}

/// Course from `from` to `to` over ground, rad; `fallback_rad` when `to` is straight above
/// or below.
fn horizontal_course(from: [f64; 3], to: [f64; 3], fallback_rad: f64) -> f64 {
    let (dn, de) = (to[0] - from[0], to[1] - from[1]);
    if dn.hypot(de) < VERTICAL_M {
        fallback_rad
    } else {
        de.atan2(dn)
    }
}

/// A NED point or difference as a nalgebra vector, m.
fn v(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a)
}
