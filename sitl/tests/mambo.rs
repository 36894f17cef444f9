//! The three laws on the Mambo rigid body, through the mixer and motor limits.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use autopilot::ControllerKind;
use sitl::harness;
use sitl::paper::PlantChoice;

#[test]
fn every_law_takes_off_from_the_ground_and_hovers_the_mambo_at_1_m() {
    for params in ["section4", "table4"] {
        let exp = common::experiment(PlantChoice::Mambo, "mambo-hover", params);
        for c in ControllerKind::ALL {
            let r = harness::run(&exp.run_spec(c, false, true));
            assert!(!r.diverged, "{c}/{params} diverged");
            let s = &r.trace.samples;
            assert_eq!(s[0].pos_ned_m[2], 0.0, "starts on the ground");
            let hold: Vec<_> = s.iter().filter(|x| x.t_s >= 10.0).collect();
            assert!(!hold.is_empty());
            let worst_alt = hold
                .iter()
                .map(|x| (-x.pos_ned_m[2] - 1.0).abs())
                .fold(0.0, f64::max);
            let worst_xy = hold
                .iter()
                .map(|x| x.pos_ned_m[0].hypot(x.pos_ned_m[1]))
                .fold(0.0, f64::max);
            assert!(
                worst_alt < 0.02,
                "{c}/{params}: altitude off by {worst_alt} m while holding"
            );
            assert!(worst_xy < 0.02, "{c}/{params}: drifted {worst_xy} m");
            // Through the mixer: collective never exceeds four rotors at full thrust.
            assert!(
                s.iter()
                    .all(|x| x.u[0] <= 4.0 * 0.3267 + 1e-9 && x.u[0] >= 0.0)
            );
        }
    }
}

#[test]
fn the_take_off_saturates_the_motors_before_settling() {
    let exp = common::experiment(PlantChoice::Mambo, "mambo-hover", "section4");
    let r = harness::run(&exp.run_spec(ControllerKind::Apid, false, true));
    let peak = r.trace.samples.iter().map(|x| x.u[0]).fold(0.0, f64::max);
    // APID's parrot gains ask for m·g + 0.8 N/m · 1 m = 1.42 N at the start, more than the
    // four rotors give (4 × 0.3267 N): the mixer caps the collective at full thrust.
    assert!(
        (peak - 4.0 * 0.3267).abs() < 1e-3,
        "peak U1 {peak} N, expected the 1.3066 N cap"
    );
}

#[test]
fn every_law_flies_the_paper_circle_on_the_mambo_within_2_cm_rms() {
    let exp = common::experiment(PlantChoice::Mambo, "paper-circle", "section4");
    for c in ControllerKind::ALL {
        let r = harness::run(&exp.run_spec(c, false, false));
        assert!(!r.diverged, "{c} diverged");
        let rms = r.metrics.rms_position_error_m;
        assert!(rms <= 0.02, "{c}: RMS {rms} m");
    }
}
