//! The flight envelope above the sonar: flights in-process on the shipped configuration,
//! judged on the simulator's truth and the estimator's log.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use autopilot::flight::commander::{Command, Phase};
use autopilot::flight::navigator::{NavCommand, NavEvent, Severity};
use sitl::inprocess::LockstepRecord;

/// Control period of the shipped world, s.
const DT_S: f64 = 0.005;

/// Take off to `high_m` (climbing through the sonar's 4 m), hold `hold_s`, descend to
/// `low_m` (through it again), hold, land. Returns every step and the messages.
fn up_and_down(
    high_m: f64,
    hold_s: f64,
    low_m: f64,
) -> (Vec<LockstepRecord>, Vec<(f64, Severity, String)>) {
    let (world, stack) = common::sitl_config();
    let mut stage = 0;
    let mut t_mark = 0.0;
    let mut texts = Vec::new();
    let rec = sitl::inprocess::fly_with(world, stack, 150 * 200, |t, st, status| {
        if let Some(s) = status {
            for e in st.take_events() {
                if let NavEvent::Text(sev, txt) = e {
                    texts.push((t, sev, txt));
                }
            }
            return stage != 4 || s.phase.is_armed();
        }
        match stage {
            0 if t >= 1.0 && st.estimate().is_valid() => {
                st.command(Command::Arm).unwrap();
                st.command(Command::Takeoff {
                    altitude_m: Some(high_m),
                })
                .unwrap();
                stage = 1;
            }
            1 if st.phase() == Phase::Hold => {
                t_mark = t;
                stage = 2;
            }
            2 if t - t_mark >= hold_s => {
                let cmd = NavCommand::Reposition {
                    north_east_m: [0.0, 0.0],
                    down_m: Some(-low_m),
                };
                st.navigate(cmd).unwrap();
                t_mark = t;
                stage = 3;
            }
            3 if t - t_mark >= 25.0 => {
                st.command(Command::Land).unwrap();
                stage = 4;
            }
            _ => {}
        }
        true
    })
    .unwrap();
    (rec, texts)
}

/// Estimated minus true height, m, per step.
fn altitude_error_m(r: &LockstepRecord) -> f64 {
    r.pos_ned_m[2] - r.status.estimate.state.pos_ned_m[2]
}

#[test]
fn climbing_and_descending_through_the_sonar_range_moves_the_altitude_estimate_without_a_step() {
    let (rec, texts) = up_and_down(8.0, 10.0, 1.0);
    let switches: Vec<usize> = (1..rec.len())
        .filter(|&k| {
            rec[k].status.estimate.status.sonar_active
                != rec[k - 1].status.estimate.status.sonar_active
                && rec[k].status.phase.is_armed()
        })
        .collect();
    // Out of the sonar's range on the way up, back in on the way down (at least).
    assert!(switches.len() >= 2, "sonar switches at steps {switches:?}");
    // A step: how far the estimate's error moves in 0.1 s, anywhere in the flight.
    let window = (0.1 / DT_S) as usize;
    let worst_step_m = (window..rec.len())
        .map(|k| (altitude_error_m(&rec[k]) - altitude_error_m(&rec[k - window])).abs())
        .fold(0.0, f64::max);
    let worst_error_m = rec
        .iter()
        .map(|r| altitude_error_m(r).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "sonar switches at {:?} s; worst 0.1 s change of the altitude error {worst_step_m:.4} m; worst error {worst_error_m:.4} m",
        switches
            .iter()
            .map(|&k| rec[k].time_us as f64 * 1e-6)
            .collect::<Vec<_>>()
    );
    assert!(
        worst_step_m <= 0.05,
        "altitude estimate stepped by {worst_step_m} m"
    );
    assert!(
        worst_error_m <= 0.3,
        "altitude error reached {worst_error_m} m"
    );
    let alarms: Vec<_> = texts
        .iter()
        .filter(|(_, s, _)| *s != Severity::Info)
        .collect();
    assert!(alarms.is_empty(), "{alarms:?}");
    // Horizontal: the flow's velocity noise grows with the height (σ·d), and the position
    // error is its integral.
    let horizontal_error_m = |r: &LockstepRecord| {
        let e = r.status.estimate.state.pos_ned_m;
        (e[0] - r.pos_ned_m[0]).hypot(e[1] - r.pos_ned_m[1])
    };
    let worst_horizontal_m = rec.iter().map(horizontal_error_m).fold(0.0, f64::max);
    eprintln!("worst horizontal error {worst_horizontal_m:.3} m");
    assert!(
        worst_horizontal_m <= 0.5,
        "horizontal error reached {worst_horizontal_m} m"
    );
    let last = rec.last().unwrap();
    assert!(!last.status.phase.is_armed(), "landed and disarmed");
    let drift_m = last.pos_ned_m[0].hypot(last.pos_ned_m[1]);
    eprintln!("touchdown {drift_m:.3} m from the take-off point");
    assert!(drift_m <= 1.0, "touched down {drift_m} m away");
}
