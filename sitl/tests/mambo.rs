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
            eprintln!(
                "{params} {c}: worst altitude error {worst_alt:.2e} m, drift {worst_xy:.2e} m"
            );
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

/// The two plants describe the same vehicle: with the rigid body's extras switched off (no
/// motor lag, drag or rotor inertia) and the paper plant given the Mambo's arm and inertia,
/// the same law flies the same circle on both to within a millimetre. This checks the
/// mixer, the rotor geometry and the quaternion dynamics against Eqs. 1–3.
#[test]
fn the_rigid_body_and_the_paper_plant_agree_when_the_rigid_body_extras_are_off() {
    use simulator::airframe::PaperAirframe;
    use sitl::harness::PlantSpec;

    let mut exp = common::experiment(PlantChoice::Mambo, "paper-circle", "section4");
    let PlantSpec::Mambo(mut body) = exp.plant else {
        panic!("mambo experiment has a rigid body");
    };
    body.rotors.motor_time_constant_s = 0.0;
    body.rotors.rotor_inertia_kg_m2 = 0.0;
    body.body.linear_drag_n_s_m = 0.0;
    body.body.angular_drag_n_m_s_rad = 0.0;
    let euler = PaperAirframe {
        mass_kg: body.body.mass_kg,
        arm_m: body.rotors.arm_xy_m,
        thrust_coefficient: body.rotors.thrust_coefficient_n_per_rad2_s2,
        drag_coefficient: body.rotors.torque_coefficient_n_m_per_rad2_s2,
        inertia_xx_kg_m2: body.body.inertia_xx_kg_m2,
        inertia_yy_kg_m2: body.body.inertia_yy_kg_m2,
        inertia_zz_kg_m2: body.body.inertia_zz_kg_m2,
        rotor_inertia_kg_m2: 0.0,
        gravity_m_s2: body.body.gravity_m_s2,
    };
    exp.nominal.rotor_inertia_kg_m2 = 0.0;
    // STA never asks for more than the rotors give on this scenario, so the mixer is exact.
    exp.plant = PlantSpec::Mambo(body);
    let rigid = harness::run(&exp.run_spec(ControllerKind::Sta, false, true));
    exp.plant = PlantSpec::Paper(euler);
    let paper = harness::run(&exp.run_spec(ControllerKind::Sta, false, true));
    assert!(!rigid.diverged && !paper.diverged);
    let n = rigid.trace.samples.len();
    assert_eq!(n, paper.trace.samples.len());
    let mut sq = 0.0;
    let mut worst: f64 = 0.0;
    for (a, b) in rigid.trace.samples.iter().zip(&paper.trace.samples) {
        let d: f64 = (0..3)
            .map(|i| (a.pos_ned_m[i] - b.pos_ned_m[i]).powi(2))
            .sum();
        sq += d;
        worst = worst.max(d.sqrt());
    }
    let rms = (sq / n as f64).sqrt();
    eprintln!("rigid body vs paper plant: RMS {rms:.3e} m, worst {worst:.3e} m");
    assert!(rms < 1e-3, "RMS difference {rms} m, worst {worst} m");
    assert!(rigid.trace.samples.iter().all(|s| s.u[0] < 4.0 * 0.3267));
}
