//! The cost of one SITL lockstep step without the transport: the simulator's world (rigid
//! body + sensors) and the autopilot's flight stack (estimator, commander, control, mixer),
//! exchanging the same MAVLink frames as the two processes, in one process. Compare with
//! `sitl bench`, which measures the two processes over TCP.

use std::path::PathBuf;
use std::time::Instant;

use autopilot::flight::commander::AutoFlight;
use autopilot::flight::stack::StackConfig;
use criterion::{Criterion, criterion_group, criterion_main};
use simulator::world::WorldConfig;
use sitl::inprocess::{InProcessSpec, fly};

fn spec(duration_s: f64) -> InProcessSpec {
    let cfg = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config");
    let world =
        WorldConfig::load(&cfg.join("world/mambo.toml"), 1).unwrap_or_else(|e| panic!("{e}"));
    let stack =
        StackConfig::load(&cfg.join("autopilot/mambo.toml")).unwrap_or_else(|e| panic!("{e}"));
    InProcessSpec {
        world,
        stack,
        flight: AutoFlight {
            arm_at_s: 1.0,
            altitude_m: 1.0,
            hold_s: (duration_s - 15.0).max(1.0),
        },
        duration_s: Some(duration_s),
        exit_after_landing: false,
        max_steps: 1_000_000,
    }
}

fn bench(c: &mut Criterion) {
    let s10 = spec(10.0);
    c.bench_function("inprocess_lockstep_10s_flight", |b| {
        b.iter(|| fly(&s10).map(|r| r.len()).unwrap_or(0))
    });
    let s60 = spec(60.0);
    let t = Instant::now();
    let steps = fly(&s60).map(|r| r.len()).unwrap_or(0);
    let wall = t.elapsed().as_secs_f64();
    println!(
        "in-process lockstep, 60 s scripted flight: {steps} steps in {wall:.3} s = {:.2} us/step, {:.0}x real time",
        wall * 1e6 / steps.max(1) as f64,
        60.0 / wall
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
