//! The paper's §4.3 flights in process (world + flight stack, no sockets), with sensor
#![allow(clippy::unwrap_used, clippy::expect_used)]
//! noise: the orbit keeps its 0.5 m radius, the square reaches every corner, both land and
//! disarm.

use sitl::inprocess::LockstepRecord;
use sitl::missions::{self, Mission};

mod common;

use common::sitl_config as config;

fn horizontal(r: &LockstepRecord) -> [f64; 2] {
    [r.pos_ned_m[0], r.pos_ned_m[1]]
}

/// Horizontal position relative to the orbit's centre.
fn from_centre(r: &LockstepRecord) -> [f64; 2] {
    let [cn, ce] = missions::ORBIT_CENTER_NE_M;
    [r.pos_ned_m[0] - cn, r.pos_ned_m[1] - ce]
}

#[test]
fn the_orbit_keeps_its_half_metre_radius_and_lands() {
    let (world, stack) = config();
    let rec = missions::fly_in_process(Mission::Orbit, world, stack, 120.0).expect("flight");
    let last = rec.last().expect("steps");
    let t_end = last.time_us as f64 * 1e-6;
    assert!(
        !last.status.phase.is_armed(),
        "not disarmed after {t_end} s"
    );
    // On the circle: from the first time within 5 cm of it, while in Track (orbiting).
    use autopilot::flight::commander::Phase;
    let orbiting: Vec<&LockstepRecord> = rec
        .iter()
        .filter(|r| r.status.phase == Phase::Track)
        .collect();
    let first_on = orbiting
        .iter()
        .position(|r| {
            let [n, e] = from_centre(r);
            (n.hypot(e) - 0.5).abs() < 0.05
        })
        .expect("reaches the circle");
    let errs: Vec<f64> = orbiting[first_on..]
        .iter()
        .map(|r| {
            let [n, e] = from_centre(r);
            n.hypot(e) - 0.5
        })
        .collect();
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    let t0 = orbiting[first_on].time_us as f64 * 1e-6;
    let t1 = orbiting.last().map_or(0.0, |r| r.time_us as f64 * 1e-6);
    eprintln!(
        "orbit: on circle {t0:.1}..{t1:.1} s, radius error RMS {rms:.4} m, mean {mean:.4} m, end {t_end:.1} s"
    );
    assert!(rms <= 0.05, "radius error RMS {rms} m");
}

#[test]
fn the_square_reaches_every_corner_and_lands() {
    let (world, stack) = config();
    let rec = missions::fly_in_process(Mission::Square, world, stack, 120.0).expect("flight");
    let last = rec.last().expect("steps");
    let t_end = last.time_us as f64 * 1e-6;
    assert!(
        !last.status.phase.is_armed(),
        "not disarmed after {t_end} s"
    );
    let pts: Vec<[f64; 2]> = rec.iter().map(horizontal).collect();
    let corners = sitl::fly_mission::corner_distances(&pts);
    eprintln!("square: corners {corners:?}");
    assert_eq!(corners.len(), 4);
    for d in corners {
        assert!(d <= missions::SQUARE_ACCEPTANCE_M, "corner missed by {d} m");
    }
    eprintln!("square: end {t_end:.1} s");
}
