//! Follow Me in process: the flight stack fed FOLLOW_TARGET samples of a target walking
//! east, as the link decodes them, judged on the simulator's truth.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use autopilot::flight::commander::{Command, Refusal};
use autopilot::flight::navigator::{Mode, NavCommand, NavEvent};
use autopilot::flight::stack::FlightStack;
use sitl::inprocess::fly_with;

/// The target walks east at this speed from (0, 0), m/s.
const WALK_M_S: f64 = 0.5;

#[test]
fn follow_me_keeps_the_distance_behind_a_walking_target_faces_it_and_holds_when_it_is_lost() {
    let (world, mut config) = common::sitl_config();
    config.guidance.follow_height_m = 2.0;
    config.guidance.follow_distance_m = 2.0;
    let mut refused_on_ground = None;
    let mut texts = Vec::new();
    let mut started = false;
    let mut follow_at = None;
    let mut next_sample = 0.0;
    // The target's samples stop at 40 s (walked 10 m from 20 s).
    let target_at = |t: f64| [0.0, WALK_M_S * (t - 20.0).max(0.0), 0.0];
    let records = fly_with(
        world,
        config,
        (60.0 / 0.005) as u64,
        |t, st: &mut FlightStack, status| {
            if status.is_some() {
                for e in st.take_events() {
                    if let NavEvent::Text(_, s) = e {
                        texts.push((t, s));
                    }
                }
                return t < 55.0;
            }
            if !started && t >= 1.0 && st.estimate().is_valid() {
                refused_on_ground = Some(st.navigate(NavCommand::SetMode(Mode::Follow)));
                st.command(Command::Arm).expect("arm");
                st.command(Command::Takeoff {
                    altitude_m: Some(1.0),
                })
                .expect("take off");
                started = true;
            }
            if t >= 10.0 && follow_at.is_none() {
                st.navigate(NavCommand::SetMode(Mode::Follow))
                    .expect("follow");
                follow_at = Some(t);
            }
            if t >= next_sample && t < 40.0 {
                next_sample += 1.0;
                let v = if t >= 20.0 { WALK_M_S } else { 0.0 };
                st.follow_target(target_at(t), [0.0, v, 0.0]);
            }
            true
        },
    )
    .expect("flight");
    assert_eq!(refused_on_ground, Some(Err(Refusal::NotFlying)));
    let at = |t_s: f64| {
        records
            .iter()
            .find(|r| r.time_us as f64 * 1e-6 >= t_s)
            .expect("a step")
    };
    // Before the walk: behind a target whose course is not known yet (taken as north), so
    // 2 m south of it, 2 m up.
    let r = at(19.0);
    assert!(
        (r.pos_ned_m[0] + 2.0).hypot(r.pos_ned_m[1]) < 0.3,
        "{:?}",
        r.pos_ned_m
    );
    assert!(
        (-r.pos_ned_m[2] - 2.0).abs() < 0.15,
        "height {}",
        -r.pos_ned_m[2]
    );
    // Walking east: 2 m behind (west of) it, facing it, from 10 s into the walk.
    let mut worst = 0.0f64;
    let mut worst_yaw = 0.0f64;
    for r in records
        .iter()
        .filter(|r| (30.0..40.0).contains(&(r.time_us as f64 * 1e-6)))
    {
        let t = r.time_us as f64 * 1e-6;
        let target = target_at(t);
        let want = [target[0], target[1] - 2.0];
        worst = worst.max((r.pos_ned_m[0] - want[0]).hypot(r.pos_ned_m[1] - want[1]));
        let yaw = r.euler_rad[2];
        worst_yaw = worst_yaw.max((yaw - std::f64::consts::FRAC_PI_2).abs());
    }
    println!("following: up to {worst:.3} m off the point, {worst_yaw:.3} rad off facing");
    assert!(worst < 0.5, "up to {worst} m off the follow point");
    assert!(
        worst_yaw < 0.1,
        "up to {worst_yaw} rad off facing the target"
    );
    // The last sample is at 39 s: lost 3 s later, said once, and the vehicle holds.
    let lost: Vec<_> = texts
        .iter()
        .filter(|(_, s)| s.starts_with("Follow: no target"))
        .collect();
    assert_eq!(lost.len(), 1, "{texts:?}");
    assert!((41.9..42.2).contains(&lost[0].0), "lost at {} s", lost[0].0);
    let (a, b) = (at(46.0), at(54.0));
    let drift = (a.pos_ned_m[0] - b.pos_ned_m[0]).hypot(a.pos_ned_m[1] - b.pos_ned_m[1]);
    assert!(drift < 0.2, "drifted {drift} m while holding");
    assert_eq!(b.status.mode, Mode::Follow);
}
