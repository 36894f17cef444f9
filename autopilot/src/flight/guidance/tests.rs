//! Kinematic tests of the followers: a point that moves each `DT_S` towards the lookahead
//! point at a fixed speed (never overshooting it), with no dynamics.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use super::*;

const DT_S: f64 = 0.005;
const SPEED_M_S: f64 = 0.5;

/// The kinematic point: position (NED m) and course over ground (rad).
struct Point {
    pos: [f64; 3],
    course_rad: f64,
}

impl Point {
    fn new(pos: [f64; 3], course_rad: f64) -> Self {
        Self { pos, course_rad }
    }

    /// Move towards `target` by at most `SPEED_M_S · DT_S`.
    fn step_towards(&mut self, target: [f64; 3]) {
        let d = [
            target[0] - self.pos[0],
            target[1] - self.pos[1],
            target[2] - self.pos[2],
        ];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if n == 0.0 {
            return;
        }
        let k = (SPEED_M_S * DT_S).min(n) / n;
        for (p, di) in self.pos.iter_mut().zip(d) {
            *p += k * di;
        }
        if d[0].hypot(d[1]) > 0.0 {
            self.course_rad = d[1].atan2(d[0]);
        }
    }
}

fn bearing(center: [f64; 3], p: [f64; 3]) -> f64 {
    (p[1] - center[1]).atan2(p[0] - center[0])
}

fn radius(center: [f64; 3], p: [f64; 3]) -> f64 {
    (p[0] - center[0]).hypot(p[1] - center[1])
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn orbit_finite(o: &OrbitOutput) -> bool {
    finite(&o.lookahead_ned) && finite(&[o.course_rad, o.yaw_rad, o.cross_track_m, o.turns])
}

fn waypoint_finite(o: &WaypointOutput) -> bool {
    finite(&o.lookahead_ned) && finite(&[o.course_rad, o.yaw_rad, o.cross_track_m])
}

/// What a kinematic orbit run measured.
struct OrbitRun {
    /// Bearing from the centre swept, unwrapped, rad (positive = clockwise in NED).
    swept_rad: f64,
    /// RMS and max of |r − R| (R as asked) after the first full turn, m.
    rms_err_m: f64,
    max_err_m: f64,
    /// Mean radius after the first turn, m.
    mean_radius_m: f64,
    /// Turn counter when `swept_rad` first reached ±4 turns.
    turns_at_four: Option<f64>,
    /// Steps in which the bearing moved against the expected direction after the first turn.
    backward_steps: usize,
    last: OrbitOutput,
    end_pos: [f64; 3],
    all_finite: bool,
}

#[allow(clippy::too_many_arguments)]
fn fly_orbit(
    follower: &mut OrbitFollower,
    start: [f64; 3],
    course_rad: f64,
    center: [f64; 3],
    radius_m: f64,
    turn: TurnDirection,
    lookahead_m: f64,
    duration_s: f64,
) -> OrbitRun {
    let mut pt = Point::new(start, course_rad);
    let expected_sign = match turn {
        TurnDirection::CounterClockwise => -1.0,
        _ => 1.0,
    };
    let mut prev_bearing = bearing(center, start);
    let mut swept = 0.0;
    let (mut sum2, mut max_err, mut sum_r, mut count) = (0.0, 0.0_f64, 0.0, 0usize);
    let mut turns_at_four = None;
    let mut backward_steps = 0;
    let mut all_finite = true;
    let mut last = None;
    let steps = (duration_s / DT_S).round() as usize;
    for _ in 0..steps {
        let out = follower.update(pt.pos, pt.course_rad, center, radius_m, turn, lookahead_m);
        all_finite &= orbit_finite(&out);
        pt.step_towards(out.lookahead_ned);
        let b = bearing(center, pt.pos);
        let db = wrap_pi(b - prev_bearing);
        prev_bearing = b;
        swept += db;
        if swept.abs() >= TAU {
            let r = radius(center, pt.pos);
            let err = (r - radius_m).abs();
            sum2 += err * err;
            max_err = max_err.max(err);
            sum_r += r;
            count += 1;
            if db * expected_sign < 0.0 {
                backward_steps += 1;
            }
        }
        if turns_at_four.is_none() && swept.abs() >= 4.0 * TAU {
            turns_at_four = Some(follower.turns());
        }
        last = Some(out);
    }
    let n = count.max(1) as f64;
    OrbitRun {
        swept_rad: swept,
        rms_err_m: (sum2 / n).sqrt(),
        max_err_m: max_err,
        mean_radius_m: sum_r / n,
        turns_at_four,
        backward_steps,
        last: last.unwrap_or(OrbitOutput {
            lookahead_ned: [f64::NAN; 3],
            course_rad: f64::NAN,
            yaw_rad: f64::NAN,
            radius_clamped: false,
            lookahead_clamped: false,
            cross_track_m: f64::NAN,
            turns: f64::NAN,
        }),
        end_pos: pt.pos,
        all_finite,
    }
}

const CENTER: [f64; 3] = [0.5, 0.5, -1.0];

#[test]
fn a_clockwise_orbit_of_half_a_metre_holds_its_radius_and_counts_four_turns() {
    let mut f = OrbitFollower::new(0.1, 0.1);
    // 0.1 m outside the circle, north of the centre, heading east.
    let start = [CENTER[0] + 0.6, CENTER[1], CENTER[2]];
    let run = fly_orbit(
        &mut f,
        start,
        FRAC_PI_2,
        CENTER,
        0.5,
        TurnDirection::Clockwise,
        0.195,
        30.0,
    );
    assert!(run.all_finite);
    assert!(!run.last.radius_clamped && !run.last.lookahead_clamped);
    // Pure pursuit of a point L ahead on the circle settles where the chord to it is tangent
    // to the path: r = √(R² − L²) = 0.4604 m, 4.0 cm inside.
    let r_pursuit = (0.5_f64 * 0.5 - 0.195 * 0.195).sqrt();
    println!(
        "orbit R=0.5 L=0.195: radius error after 1 turn rms {:.4} m max {:.4} m, mean r {:.4} m (pursuit r {:.4}), swept {:.2} turns, counter {:.3}",
        run.rms_err_m,
        run.max_err_m,
        run.mean_radius_m,
        r_pursuit,
        run.swept_rad / TAU,
        run.last.turns
    );
    assert!(run.max_err_m < 0.05, "max radius error {}", run.max_err_m);
    assert!(run.rms_err_m < 0.045, "rms radius error {}", run.rms_err_m);
    assert!((run.mean_radius_m - r_pursuit).abs() < 0.005);
    // Clockwise in NED: the bearing from the centre increases, every step after turn one.
    assert!(run.swept_rad > 4.0 * TAU, "swept {}", run.swept_rad);
    assert_eq!(run.backward_steps, 0);
    let at_four = run.turns_at_four.unwrap_or(f64::NAN);
    assert!(
        (at_four - 4.0).abs() < 0.01,
        "counter at four circles: {at_four}"
    );
    assert!((run.last.turns - run.swept_rad / TAU).abs() < 0.01);
    assert_eq!(f.turns(), run.last.turns);
    assert!((run.last.cross_track_m - (0.5 - r_pursuit)).abs() < 0.005);
}

#[test]
fn a_clockwise_orbit_flies_north_east_south_west() {
    // From north of the centre, clockwise seen from above goes east first (+y in NED).
    let mut f = OrbitFollower::new(0.1, 0.1);
    let start = [CENTER[0] + 0.5, CENTER[1], CENTER[2]];
    let out = f.update(start, 0.0, CENTER, 0.5, TurnDirection::Clockwise, 0.195);
    assert!(
        out.lookahead_ned[1] > start[1] + 0.1,
        "{:?}",
        out.lookahead_ned
    );
    assert!(
        out.course_rad > 0.0 && out.course_rad < PI,
        "{}",
        out.course_rad
    );
    // Yaw faces the centre (due south from here).
    assert!((out.yaw_rad.abs() - PI).abs() < 1e-9, "{}", out.yaw_rad);
    let mut f = OrbitFollower::new(0.1, 0.1);
    let out = f.update(
        start,
        0.0,
        CENTER,
        0.5,
        TurnDirection::CounterClockwise,
        0.195,
    );
    assert!(
        out.lookahead_ned[1] < start[1] - 0.1,
        "{:?}",
        out.lookahead_ned
    );
}

#[test]
fn a_counter_clockwise_orbit_flies_the_other_way_and_counts_positive_turns() {
    let mut f = OrbitFollower::new(0.1, 0.1);
    let start = [CENTER[0] + 0.4, CENTER[1], CENTER[2]];
    let run = fly_orbit(
        &mut f,
        start,
        -FRAC_PI_2,
        CENTER,
        0.5,
        TurnDirection::CounterClockwise,
        0.195,
        25.0,
    );
    assert!(run.all_finite);
    assert!(run.swept_rad < -3.5 * TAU, "swept {}", run.swept_rad);
    assert_eq!(run.backward_steps, 0);
    assert!(run.last.turns > 3.5, "turns {}", run.last.turns);
    assert!((run.last.turns + run.swept_rad / TAU).abs() < 0.01);
    assert!(run.max_err_m < 0.05);
}

#[test]
fn a_minimum_orbit_radius_of_one_metre_turns_a_half_metre_orbit_into_a_one_metre_one() {
    // The trap of §6.2: R ≤ MinOrbitRadius silently becomes MinOrbitRadius.
    let mut f = OrbitFollower::new(1.0, 0.1);
    let start = [CENTER[0] + 0.6, CENTER[1], CENTER[2]];
    let run = fly_orbit(
        &mut f,
        start,
        FRAC_PI_2,
        CENTER,
        0.5,
        TurnDirection::Clockwise,
        0.195,
        30.0,
    );
    assert!(run.all_finite);
    assert!(run.last.radius_clamped);
    let r_pursuit = (1.0_f64 - 0.195 * 0.195).sqrt();
    assert!(
        (run.mean_radius_m - r_pursuit).abs() < 0.01,
        "mean r {}",
        run.mean_radius_m
    );
    assert!(
        run.last.cross_track_m < 0.05,
        "from the 1 m circle: {}",
        run.last.cross_track_m
    );
    // A radius equal to the minimum is clamped too (≤), and flagged.
    let mut f = OrbitFollower::new(0.5, 0.1);
    let out = f.update(start, 0.0, CENTER, 0.5, TurnDirection::Clockwise, 0.195);
    assert!(out.radius_clamped);
}

#[test]
fn a_start_on_the_centre_heads_out_along_the_course_without_nan() {
    let mut f = OrbitFollower::new(0.1, 0.1);
    let out = f.update(CENTER, 0.3, CENTER, 0.5, TurnDirection::Clockwise, 0.195);
    assert!(orbit_finite(&out));
    let expected = [
        CENTER[0] + 0.5 * 0.3_f64.cos(),
        CENTER[1] + 0.5 * 0.3_f64.sin(),
        CENTER[2],
    ];
    for (got, want) in out.lookahead_ned.iter().zip(expected) {
        assert!((got - want).abs() < 1e-12, "{:?}", out.lookahead_ned);
    }
    assert_eq!(out.course_rad, 0.3);
    assert_eq!(out.cross_track_m, 0.5);
    let run = fly_orbit(
        &mut f,
        CENTER,
        0.3,
        CENTER,
        0.5,
        TurnDirection::Clockwise,
        0.195,
        20.0,
    );
    assert!(run.all_finite);
    assert!(run.swept_rad > 2.0 * TAU);
    assert!(run.max_err_m < 0.05, "max err {}", run.max_err_m);
}

#[test]
fn far_from_the_circle_the_lookahead_is_the_nearest_point_of_the_circle() {
    let mut f = OrbitFollower::new(0.1, 0.1);
    let p = [CENTER[0], CENTER[1] + 3.0, 0.0];
    let out = f.update(p, 0.0, CENTER, 0.5, TurnDirection::Clockwise, 0.195);
    assert!((out.lookahead_ned[0] - CENTER[0]).abs() < 1e-12);
    assert!((out.lookahead_ned[1] - (CENTER[1] + 0.5)).abs() < 1e-12);
    assert_eq!(out.lookahead_ned[2], CENTER[2]);
    assert!((out.cross_track_m - 2.5).abs() < 1e-12);
    assert!((out.course_rad.abs() - PI / 2.0).abs() < 1e-12 && out.course_rad < 0.0);
    assert_eq!(out.yaw_rad, out.course_rad);
    assert_eq!(out.turns, 0.0);
}

#[test]
fn a_short_lookahead_is_raised_and_flagged_and_a_long_one_is_cut_to_nine_tenths_of_r() {
    let mut f = OrbitFollower::new(0.1, 0.1);
    let p = [CENTER[0] + 0.5, CENTER[1], CENTER[2]];
    let out = f.update(p, 0.0, CENTER, 0.5, TurnDirection::Clockwise, 0.05);
    assert!(out.lookahead_clamped);
    let l = (out.lookahead_ned[0] - p[0]).hypot(out.lookahead_ned[1] - p[1]);
    assert!((l - 0.1).abs() < 1e-12, "lookahead used {l}");
    let out = f.update(p, 0.0, CENTER, 0.5, TurnDirection::Clockwise, 2.0);
    assert!(!out.lookahead_clamped);
    let l = (out.lookahead_ned[0] - p[0]).hypot(out.lookahead_ned[1] - p[1]);
    assert!((l - 0.45).abs() < 1e-12, "lookahead used {l}");
}

#[test]
fn a_new_centre_or_radius_and_a_reset_zero_the_turn_counter() {
    let mut f = OrbitFollower::new(0.1, 0.1);
    let start = [CENTER[0] + 0.5, CENTER[1], CENTER[2]];
    let run = fly_orbit(
        &mut f,
        start,
        FRAC_PI_2,
        CENTER,
        0.5,
        TurnDirection::Clockwise,
        0.195,
        8.0,
    );
    assert!(run.last.turns > 1.0);
    f.reset_turns();
    assert_eq!(f.turns(), 0.0);
    // Flying on from where it was: 3 s at 0.5 m/s on a 0.46 m circle is 0.52 turns.
    let run = fly_orbit(
        &mut f,
        run.end_pos,
        FRAC_PI_2,
        CENTER,
        0.5,
        TurnDirection::Clockwise,
        0.195,
        3.0,
    );
    assert!(
        (run.last.turns - run.swept_rad / TAU).abs() < 0.01,
        "{}",
        run.last.turns
    );
    assert!(
        run.last.turns > 0.45 && run.last.turns < 0.6,
        "{}",
        run.last.turns
    );
    let p = run.last.lookahead_ned;
    let out = f.update(p, 0.0, CENTER, 0.6, TurnDirection::Clockwise, 0.195);
    assert_eq!(out.turns, 0.0);
    let moved = [CENTER[0] + 0.01, CENTER[1], CENTER[2]];
    f.update(p, 0.0, CENTER, 0.6, TurnDirection::Clockwise, 0.195);
    let out = f.update(p, 0.0, moved, 0.6, TurnDirection::Clockwise, 0.195);
    assert_eq!(out.turns, 0.0);
}

#[test]
fn an_automatic_direction_follows_the_course_on_entry() {
    // North of the centre heading west: counter-clockwise is the way the vehicle goes.
    let start = [CENTER[0] + 0.5, CENTER[1], CENTER[2]];
    let mut f = OrbitFollower::new(0.1, 0.1);
    let run = fly_orbit(
        &mut f,
        start,
        -FRAC_PI_2,
        CENTER,
        0.5,
        TurnDirection::Auto,
        0.195,
        10.0,
    );
    assert!(run.swept_rad < -TAU, "swept {}", run.swept_rad);
    assert!(run.last.turns > 1.0, "turns {}", run.last.turns);
    // Heading east: clockwise.
    let mut f = OrbitFollower::new(0.1, 0.1);
    let run = fly_orbit(
        &mut f,
        start,
        FRAC_PI_2,
        CENTER,
        0.5,
        TurnDirection::Auto,
        0.195,
        10.0,
    );
    assert!(run.swept_rad > TAU, "swept {}", run.swept_rad);
    assert!(run.last.turns > 1.0, "turns {}", run.last.turns);
}

// ---------------------------------------------------------------------------------------
// Waypoint follower

/// The paper's square (canonical (0,0,1) → (1.5,0,1) → (1.5,1.5,1) → (0,1.5,1) → (0,0,1)),
/// in NED: y and z change sign.
const SQUARE: [[f64; 3]; 5] = [
    [0.0, 0.0, -1.0],
    [1.5, 0.0, -1.0],
    [1.5, -1.5, -1.0],
    [0.0, -1.5, -1.0],
    [0.0, 0.0, -1.0],
];

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Distance of `p` from the segment a–b and where along it p projects (0..1).
fn to_segment(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> (f64, f64) {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0);
    let q = [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]];
    (dist(p, q), t)
}

/// What a kinematic waypoint run measured.
struct WaypointRun {
    targets: Vec<usize>,
    closest: Vec<f64>,
    finished_at_step: Option<usize>,
    finished_pos: [f64; 3],
    /// Max distance from the leg on legs 2–4, per sixth of the leg (by projection), m.
    leg_profile_m: [f64; 6],
    all_finite: bool,
    clamped: bool,
}

fn fly_waypoints(
    f: &mut WaypointFollower,
    start: [f64; 3],
    waypoints: &[[f64; 3]],
    lookahead_m: f64,
    max_steps: usize,
) -> WaypointRun {
    let mut pt = Point::new(start, 0.0);
    let mut run = WaypointRun {
        targets: Vec::new(),
        closest: vec![f64::INFINITY; waypoints.len()],
        finished_at_step: None,
        finished_pos: [f64::NAN; 3],
        leg_profile_m: [0.0; 6],
        all_finite: true,
        clamped: false,
    };
    for step in 0..max_steps {
        let out = f.update(pt.pos, pt.course_rad, waypoints, lookahead_m);
        run.all_finite &= waypoint_finite(&out);
        run.clamped |= out.lookahead_clamped;
        if run.targets.last() != Some(&out.target_index) {
            run.targets.push(out.target_index);
        }
        if out.finished {
            run.finished_at_step = Some(step);
            run.finished_pos = pt.pos;
            break;
        }
        pt.step_towards(out.lookahead_ned);
        for (k, wp) in waypoints.iter().enumerate() {
            run.closest[k] = run.closest[k].min(dist(pt.pos, *wp));
        }
        let e = out.target_index;
        if e >= 2 && e < waypoints.len() {
            let (d, t) = to_segment(pt.pos, waypoints[e - 1], waypoints[e]);
            let bin = ((t * 6.0) as usize).min(5);
            run.leg_profile_m[bin] = run.leg_profile_m[bin].max(d);
        }
    }
    run
}

#[test]
fn the_square_is_flown_corner_by_corner_and_finishes() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    // 0.1 m off the first leg (west of it).
    let start = [0.0, -0.1, -1.0];
    let run = fly_waypoints(&mut f, start, &SQUARE, 0.2, 10_000);
    assert!(run.all_finite && !run.clamped);
    assert_eq!(run.targets, vec![1, 2, 3, 4]);
    let step = run.finished_at_step.unwrap_or(usize::MAX);
    let profile: Vec<f64> = run
        .leg_profile_m
        .iter()
        .map(|d| (d * 1e4).round() / 1e4)
        .collect();
    println!(
        "square: closest to corners 1..4 {:?} m; max cross-track on legs 2-4 per sixth of leg {:?} m; finished after {:.2} s",
        &run.closest[1..],
        profile,
        step as f64 * DT_S
    );
    for k in 1..5 {
        assert!(run.closest[k] < 0.2, "corner {k}: {}", run.closest[k]);
    }
    assert!(dist(run.finished_pos, SQUARE[4]) <= 0.2 + 1e-9);
    // 6 m of path at 0.5 m/s is 12 s; the corners cut save a little.
    assert!(
        step as f64 * DT_S > 10.0 && step as f64 * DT_S < 12.5,
        "{step}"
    );
    // The corner is cut by up to R_tr; the offset then decays over about L per e-fold.
    let p = run.leg_profile_m;
    assert!(p[0] <= 0.2 + 1e-9, "{p:?}");
    assert!(
        p[2] < 0.03 && p[3] < 0.006 && p[4] < 0.002 && p[5] < 0.001,
        "{p:?}"
    );
    assert!(p.windows(2).all(|w| w[1] <= w[0]), "{p:?}");
}

#[test]
fn on_a_leg_the_lookahead_point_is_l_ahead_and_the_cross_track_is_the_offset() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    let p = [0.5, 0.1, -1.0];
    let out = f.update(p, 0.0, &SQUARE, 0.2);
    assert_eq!(out.target_index, 1);
    assert!(!out.finished);
    assert!((out.cross_track_m - 0.1).abs() < 1e-12);
    assert!((dist(out.lookahead_ned, p) - 0.2).abs() < 1e-12);
    let ahead = 0.5 + (0.2_f64 * 0.2 - 0.1 * 0.1).sqrt();
    assert!(
        (out.lookahead_ned[0] - ahead).abs() < 1e-12,
        "{:?}",
        out.lookahead_ned
    );
    assert_eq!(out.yaw_rad, out.course_rad);
    assert!(
        out.course_rad < 0.0,
        "towards the leg, west of north: {}",
        out.course_rad
    );
}

#[test]
fn a_point_far_from_the_path_gets_a_grown_lookahead_that_reaches_it() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    let p = [0.7, 2.0, -1.0];
    let out = f.update(p, 0.0, &SQUARE, 0.2);
    assert!((out.cross_track_m - 2.0).abs() < 1e-12);
    assert!((dist(out.lookahead_ned, p) - 2.02).abs() < 1e-9);
    assert!(waypoint_finite(&out));
}

#[test]
fn a_short_lookahead_is_raised_to_the_minimum_and_flagged() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    let p = [0.5, 0.0, -1.0];
    let out = f.update(p, 0.0, &SQUARE, 0.01);
    assert!(out.lookahead_clamped);
    assert!((dist(out.lookahead_ned, p) - 0.1).abs() < 1e-12);
    let run = fly_waypoints(&mut f, [0.0, 0.0, -1.0], &SQUARE, 0.01, 10_000);
    assert!(run.all_finite && run.clamped);
    assert_eq!(run.targets, vec![1, 2, 3, 4]);
    assert!(run.finished_at_step.is_some());
}

#[test]
fn coincident_waypoints_are_flown_as_one_and_named_by_the_first() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    let wps = [
        SQUARE[0], SQUARE[0], SQUARE[1], SQUARE[1], SQUARE[1], SQUARE[2],
    ];
    let run = fly_waypoints(&mut f, [0.0, -0.1, -1.0], &wps, 0.2, 10_000);
    assert!(run.all_finite);
    assert_eq!(run.targets, vec![2, 5]);
    assert!(run.finished_at_step.is_some());
    // All the same point: one waypoint, flown to from where the vehicle is.
    let mut f = WaypointFollower::new(0.2, 0.1);
    let same = [SQUARE[1]; 3];
    let run = fly_waypoints(&mut f, [0.0, 0.0, -1.0], &same, 0.2, 10_000);
    assert!(run.all_finite);
    assert_eq!(run.targets, vec![0]);
    assert!(dist(run.finished_pos, SQUARE[1]) <= 0.2 + 1e-9);
}

#[test]
fn an_empty_list_holds_the_position_and_is_finished() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    let p = [0.3, -0.2, -1.0];
    let out = f.update(p, 1.0, &[], 0.2);
    assert_eq!(out.lookahead_ned, p);
    assert_eq!(out.course_rad, 1.0);
    assert_eq!(out.yaw_rad, 1.0);
    assert!(out.finished);
    assert_eq!(out.cross_track_m, 0.0);
}

#[test]
fn a_single_waypoint_is_flown_from_where_the_list_was_given() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    let target = [1.0, 1.0, -1.0];
    let run = fly_waypoints(&mut f, [0.0, 0.0, -1.0], &[target], 0.2, 10_000);
    assert!(run.all_finite);
    assert_eq!(run.targets, vec![0]);
    let d = dist(run.finished_pos, target);
    assert!(d <= 0.2 + 1e-9 && d > 0.19, "{d}");
    // Given while on the waypoint: finished at once, no NaN.
    let mut f = WaypointFollower::new(0.2, 0.1);
    let out = f.update(target, 0.0, &[target], 0.2);
    assert!(waypoint_finite(&out) && out.finished);
    assert_eq!(out.lookahead_ned, target);
}

#[test]
fn a_new_list_starts_again_at_its_first_leg() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    let run = fly_waypoints(&mut f, [0.0, -0.1, -1.0], &SQUARE, 0.2, 1_000);
    assert_eq!(run.targets, vec![1, 2]);
    // The same list again keeps its place (and moves on: p is beyond the end of leg 2).
    let p = [0.75, -1.5, -1.0];
    assert_eq!(f.update(p, 0.0, &SQUARE, 0.2).target_index, 3);
    // The square shifted by 1 cm is a new list: back to its leg 1.
    let shifted: Vec<[f64; 3]> = SQUARE.iter().map(|w| [w[0] + 0.01, w[1], w[2]]).collect();
    let out = f.update(p, 0.0, &shifted, 0.2);
    assert_eq!(out.target_index, 1);
    assert!(
        (out.cross_track_m - 1.5).abs() < 1e-9,
        "{}",
        out.cross_track_m
    );
    // And so does a reset (without it, p would move the follower on to leg 3).
    let run = fly_waypoints(&mut f, [0.0, -0.1, -1.0], &SQUARE, 0.2, 1_000);
    assert_eq!(run.targets, vec![1, 2]);
    f.reset();
    assert_eq!(f.update(p, 0.0, &SQUARE, 0.2).target_index, 1);
}

#[test]
fn a_vertical_leg_keeps_the_course_and_climbs() {
    let mut f = WaypointFollower::new(0.2, 0.1);
    let wps = [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, -1.0]];
    let out = f.update([0.0, 0.0, -0.3], 0.7, &wps, 0.2);
    assert!(waypoint_finite(&out));
    assert_eq!(out.course_rad, 0.7);
    assert!(
        (out.lookahead_ned[2] + 0.5).abs() < 1e-12,
        "{:?}",
        out.lookahead_ned
    );
}
