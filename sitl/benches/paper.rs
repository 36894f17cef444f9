//! Benchmarks of the in-process closed loop: one control + plant step (5 ms of simulated
//! time: one controller update and five RK4 physics steps) on each plant, and whole 60 s
//! paper-circle runs. Ends by printing simulated seconds per wall-clock second.
//!
//! Run: `cargo bench -p sitl --bench paper`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use autopilot::flight::control::mixer::Mixer;
use autopilot::{Controller, ControllerKind};
use criterion::Criterion;
use nalgebra::Vector3;
use simulator::environment::Disturbance;
use simulator::model::paper_plant::{PaperPlant, PaperState};
use simulator::model::rigid_body::{RigidBody, RigidBodyState};
use sitl::harness::{self, PlantSpec};
use sitl::paper::{Experiment, PlantChoice};

fn experiment(plant: PlantChoice) -> Experiment {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config");
    Experiment::load(
        &dir,
        plant,
        &dir.join("scenarios/paper-circle.toml"),
        &dir.join("controllers/section4.toml"),
    )
    .expect("shipped config")
}

fn bench_steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("control_plus_plant_step_5ms");
    for plant in [PlantChoice::Paper, PlantChoice::Mambo] {
        let exp = experiment(plant);
        for kind in ControllerKind::ALL {
            let name = format!("{}_{}", exp.plant.name(), kind.name());
            let mut controller = Controller::new(kind, &exp.controllers, exp.nominal);
            let reference = exp.scenario.reference.at(10.0);
            let d = Disturbance::default();
            match exp.plant {
                PlantSpec::Paper(a) => {
                    let mut p = PaperPlant::new(
                        a,
                        PaperState {
                            pos_ned_m: reference.pos_ned_m,
                            ..PaperState::default()
                        },
                    );
                    g.bench_function(&name, |b| {
                        b.iter(|| {
                            let state = harness::measured_paper(p.state());
                            let out = controller.update(&state, black_box(&reference), 0.005);
                            for _ in 0..5 {
                                p.step(out.u, &d, 0.001);
                            }
                        })
                    });
                }
                PlantSpec::Mambo(a) => {
                    let mixer = Mixer::new(&exp.nominal);
                    let mut body = RigidBody::new(
                        a,
                        RigidBodyState::at_rest(Vector3::from(reference.pos_ned_m), 0.0),
                    );
                    g.bench_function(&name, |b| {
                        b.iter(|| {
                            let state = harness::measured_rigid_body(body.state());
                            let out = controller.update(&state, black_box(&reference), 0.005);
                            let m = mixer.mix(out.u);
                            for _ in 0..5 {
                                body.step(m.motor_cmd, &d, Vector3::zeros(), 0.001);
                            }
                        })
                    });
                }
            }
        }
    }
    g.finish();
}

fn bench_runs(c: &mut Criterion) {
    let mut g = c.benchmark_group("paper_circle_60s_run");
    g.sample_size(10);
    g.measurement_time(std::time::Duration::from_secs(8));
    for plant in [PlantChoice::Paper, PlantChoice::Mambo] {
        let exp = experiment(plant);
        for kind in ControllerKind::ALL {
            let name = format!("{}_{}", exp.plant.name(), kind.name());
            g.bench_function(&name, |b| {
                b.iter(|| harness::run(black_box(&exp.run_spec(kind, true, false))))
            });
        }
    }
    g.finish();
}

/// Simulated seconds per wall second of whole 60 s runs, single-threaded, best of 5.
fn print_realtime_factors() {
    println!("\nsimulated seconds per wall-clock second (60 s perturbed paper circle, one core):");
    for plant in [PlantChoice::Paper, PlantChoice::Mambo] {
        let exp = experiment(plant);
        for kind in ControllerKind::ALL {
            let spec = exp.run_spec(kind, true, false);
            let best = (0..5)
                .map(|_| {
                    let t0 = Instant::now();
                    black_box(harness::run(&spec));
                    t0.elapsed().as_secs_f64()
                })
                .fold(f64::INFINITY, f64::min);
            println!(
                "  {:<6} {:<5} {:>9.0}x real time ({:.2} ms per 60 s run)",
                exp.plant.name(),
                kind.name(),
                exp.scenario.duration_s / best,
                best * 1e3
            );
        }
    }
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench_steps(&mut c);
    bench_runs(&mut c);
    c.final_summary();
    print_realtime_factors();
}
