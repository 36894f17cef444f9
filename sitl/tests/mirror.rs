//! The NED implementation against the z-up equations of `spec/control.md` §1.2.
//!
//! The paper's circle is flown twice by the same NED controller: once on the NED paper
//! plant, once on the z-up plant written verbatim from the spec behind the mirror map
//! z_up = −z_ned, y_up = −y_ned, θ_up = −θ_ned, ψ_up = −ψ_ned (U3, U4 and Ωd change sign).
//! The two must give the same errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use autopilot::ControllerKind;
use autopilot::flight::types::VehicleState;
use simulator::airframe::PaperAirframe;
use simulator::environment::Disturbance;
use simulator::model::paper_plant::{PaperCoefficients, omega_d_from_inputs};
use sitl::harness::{self, LoopPlant};
use sitl::paper::PlantChoice;

/// Signs of the mirror map on (pos, vel, euler, euler rate).
const MIRROR: [f64; 3] = [1.0, -1.0, -1.0];

/// The z-up paper plant, equations verbatim from the spec (state: x, y, z, ẋ, ẏ, ż, φ, θ, ψ,
/// φ̇, θ̇, ψ̇ with z up).
struct ZupPlant {
    a: PaperAirframe,
    c: PaperCoefficients,
    x: [f64; 12],
    u: [f64; 4],
}

impl ZupPlant {
    fn deriv(&self, x: &[f64; 12], d: &[f64; 6]) -> [f64; 12] {
        let (sphi, cphi) = x[6].sin_cos();
        let (sth, cth) = x[7].sin_cos();
        let (spsi, cpsi) = x[8].sin_cos();
        let (dphi, dth, dpsi) = (x[9], x[10], x[11]);
        let c = &self.c;
        let u = self.u;
        let od = omega_d_from_inputs(u, self.a.thrust_coefficient, self.a.drag_coefficient);
        let t = u[0] / self.a.mass_kg;
        [
            x[3],
            x[4],
            x[5],
            t * (cphi * sth * cpsi + sphi * spsi) + d[0],
            t * (cphi * sth * spsi - sphi * cpsi) + d[1],
            -self.a.gravity_m_s2 + t * cphi * cth + d[2],
            dphi,
            dth,
            dpsi,
            c.a1 * dpsi * dth - c.a2 * od * dth + c.b1 * u[1] + d[3],
            c.a3 * dpsi * dphi + c.a4 * od * dphi + c.b2 * u[2] + d[4],
            c.a5 * dth * dphi + c.b3 * u[3] + d[5],
        ]
    }
}

impl LoopPlant for ZupPlant {
    fn measured(&self) -> VehicleState {
        let x = &self.x;
        let m = |i: usize| std::array::from_fn(|k| MIRROR[k] * x[i + k]);
        VehicleState {
            pos_ned_m: m(0),
            vel_ned_m_s: m(3),
            euler_rad: m(6),
            euler_rate_rad_s: m(9),
        }
    }

    fn apply(&mut self, u: [f64; 4]) -> [f64; 4] {
        self.u = [u[0], u[1], -u[2], -u[3]];
        u
    }

    fn step(&mut self, d: &Disturbance, h: f64) {
        let l = d.lin_acc_ned_m_s2;
        let w = d.ang_acc_rad_s2;
        let d_up = [l[0], -l[1], -l[2], w[0], -w[1], -w[2]];
        let x0 = self.x;
        let add = |k: &[f64; 12], s: f64| std::array::from_fn(|i| x0[i] + s * k[i]);
        let k1 = self.deriv(&x0, &d_up);
        let k2 = self.deriv(&add(&k1, 0.5 * h), &d_up);
        let k3 = self.deriv(&add(&k2, 0.5 * h), &d_up);
        let k4 = self.deriv(&add(&k3, h), &d_up);
        self.x =
            std::array::from_fn(|i| x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
}

#[test]
fn the_circle_flown_on_the_z_up_equations_gives_the_same_errors_as_on_the_ned_plant() {
    let exp = common::experiment(PlantChoice::Paper, "paper-circle", "section4");
    let a = PaperAirframe::table1();
    let (pos, yaw) = harness::initial_pose(&exp.scenario);
    for c in ControllerKind::ALL {
        for perturbed in [false, true] {
            let spec = exp.run_spec(c, perturbed, false);
            let ned = harness::run(&spec).metrics;
            let mut x = [0.0; 12];
            for k in 0..3 {
                x[k] = MIRROR[k] * pos[k];
            }
            x[8] = -yaw;
            let zup = harness::run_on(
                &spec,
                ZupPlant {
                    a,
                    c: PaperCoefficients::from_airframe(&a),
                    x,
                    u: [0.0; 4],
                },
            )
            .metrics;
            let pairs = ned.ise.to_array().into_iter().zip(zup.ise.to_array());
            for (axis, (p, q)) in ["x", "y", "z", "roll", "pitch", "yaw"].iter().zip(pairs) {
                let tol = 1e-9 * p.abs().max(1e-12);
                assert!(
                    (p - q).abs() <= tol,
                    "{c} perturbed={perturbed} {axis}: NED {p} vs z-up {q}"
                );
            }
            assert!((ned.rms_position_error_m - zup.rms_position_error_m).abs() < 1e-12);
        }
    }
}

#[test]
fn a_sign_error_in_the_z_up_plant_would_be_caught() {
    // Flip the mirror of y only: the same controller then fights a wrong plant and the
    // errors differ, so the test above can fail.
    let exp = common::experiment(PlantChoice::Paper, "paper-circle", "section4");
    let a = PaperAirframe::table1();
    let spec = exp.run_spec(ControllerKind::Apid, false, false);
    let ned = harness::run(&spec).metrics;
    struct Wrong(ZupPlant);
    impl LoopPlant for Wrong {
        fn measured(&self) -> VehicleState {
            let mut s = self.0.measured();
            s.pos_ned_m[1] = -s.pos_ned_m[1];
            s.vel_ned_m_s[1] = -s.vel_ned_m_s[1];
            s
        }
        fn apply(&mut self, u: [f64; 4]) -> [f64; 4] {
            self.0.apply(u)
        }
        fn step(&mut self, d: &Disturbance, h: f64) {
            self.0.step(d, h)
        }
    }
    let mut x = [0.0; 12];
    x[1] = 1.0; // y_ned = 1 read through the wrong mirror
    let wrong = harness::run_on(
        &spec,
        Wrong(ZupPlant {
            a,
            c: PaperCoefficients::from_airframe(&a),
            x,
            u: [0.0; 4],
        }),
    );
    assert!(wrong.diverged || (wrong.metrics.ise.y - ned.ise.y).abs() > 1e-3);
}
