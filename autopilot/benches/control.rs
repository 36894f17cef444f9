//! One control step of each law (APID, STA, tanh SMC): the cascade controller's
//! `Controller::update` from a hover-like state 5 cm off the reference (`sitl bench` times
//! the same call, see `sitl/src/bench_micro.rs`).

use std::hint::black_box;
use std::path::PathBuf;

use autopilot::ControllerKind;
use autopilot::flight::control::Controller;
use autopilot::flight::stack::StackConfig;
use autopilot::flight::types::{PositionReference, VehicleState};
use criterion::{Criterion, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let cfg = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/autopilot/mambo.toml");
    let stack = StackConfig::load(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let state = VehicleState {
        pos_ned_m: [0.05, -0.03, -0.95],
        vel_ned_m_s: [0.01, 0.02, -0.01],
        euler_rad: [0.01, -0.02, 0.1],
        euler_rate_rad_s: [0.001, 0.002, -0.001],
    };
    let reference = PositionReference {
        pos_ned_m: [0.0, 0.0, -1.0],
        yaw_rad: 0.1,
        ..PositionReference::default()
    };
    for kind in [
        ControllerKind::Apid,
        ControllerKind::Sta,
        ControllerKind::Tanh,
    ] {
        let fresh = Controller::new(kind, &stack.controller_config, stack.nominal);
        c.bench_function(&format!("control_step_{}", kind.name()), |b| {
            b.iter_batched_ref(
                || fresh.clone(),
                |ctl| black_box(ctl.update(black_box(&state), black_box(&reference), 0.005)),
                criterion::BatchSize::SmallInput,
            )
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
