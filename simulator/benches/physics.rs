//! One RK4 step of the Mambo rigid body, and one world step (the RK4 sub-steps of a 5 ms
//! control period, wind and every sensor), at the hover command (`sitl bench` times the
//! same calls, see `sitl/src/bench_micro.rs`).

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use simulator::environment::Disturbance;
use simulator::model::rigid_body::{RigidBody, RigidBodyState};
use simulator::world::{World, WorldConfig, hover_command};

fn bench(c: &mut Criterion) {
    let cfg = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/world/mambo.toml");
    let world = WorldConfig::load(&cfg, 1).unwrap_or_else(|e| panic!("{e}"));
    let hover = hover_command(&world.airframe);
    let dt = world.control_period_s / f64::from(world.physics_substeps.max(1));
    let initial = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, -1.0), 0.0);
    let d = Disturbance::default();
    c.bench_function("rigid_body_rk4_step", |b| {
        b.iter_batched_ref(
            || RigidBody::new(world.airframe, initial),
            |body| {
                body.step(black_box([hover; 4]), &d, Vector3::zeros(), dt);
                black_box(body.state().pos_ned_m)
            },
            criterion::BatchSize::SmallInput,
        )
    });
    let mut w = World::new(world.clone()).unwrap_or_else(|e| panic!("{e}"));
    c.bench_function("world_step_with_sensors", |b| {
        b.iter(|| black_box(w.step(black_box([hover; 4]))))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
