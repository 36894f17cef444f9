//! Determinism of the two-process SITL: the same seed gives the same truth trajectory, bit
//! for bit, and the in-process harness fed the same sensor frames (through the same MAVLink
//! encoding, so with the same f32 quantisation) commands the same motors, step for step.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use std::path::{Path, PathBuf};
use std::time::Duration;

use e2e::{options, out_dir, start};
use sitl::flight_log::Table;
use sitl::launcher::wait_timeout;

/// A scripted flight (no ground station): arm at 1 s, take off to 1 m, hold 3 s, land.
fn scripted_run(test: &str, seed: u64) -> PathBuf {
    scripted_run_over(test, seed, false)
}

/// [`scripted_run`], over a Unix-domain socket instead of TCP when `unix`.
fn scripted_run_over(test: &str, seed: u64, unix: bool) -> PathBuf {
    let dir = out_dir(test);
    let mut o = options(seed, &dir);
    if unix {
        o.sim_unix = Some(dir.join("sim.sock"));
    }
    o.autopilot_args = [
        "--auto-takeoff",
        "1.0",
        "--auto-hold",
        "3",
        "--exit-after-landing",
        "--log-epoch",
        "1798137203",
    ]
    .map(String::from)
    .to_vec();
    let mut sitl = start(o);
    let status = wait_timeout(&mut sitl.autopilot, "autopilot", Duration::from_secs(120))
        .unwrap()
        .expect("scripted flight did not finish");
    assert!(status.success(), "autopilot: {status}");
    // The simulator sees the autopilot go and exits by itself (flushing its log).
    wait_timeout(&mut sitl.simulator, "simulator", Duration::from_secs(5))
        .unwrap()
        .expect("simulator did not exit after the autopilot");
    dir.join("simulator.csv")
}

/// The one ULog file a scripted run wrote (its simulator log is `sim_log`), by name and
/// bytes.
fn ulog_of(sim_log: &Path) -> (PathBuf, Vec<u8>) {
    let dir = sim_log.parent().unwrap().join("log");
    let files = sitl::fly::ulog_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let rel = files[0].strip_prefix(&dir).unwrap().to_path_buf();
    (rel, std::fs::read(&files[0]).unwrap())
}

/// The messages of a ULog file with the vehicle's identity blanked: the system id (1 +
/// instance; each run gets a free instance) in `sys_uuid` and in `vehicle_status`.
fn without_identity(bytes: &[u8]) -> Vec<Vec<u8>> {
    use autopilot::ulog::topics::{self, VEHICLE_STATUS};
    let status_id = topics::id_of(&VEHICLE_STATUS).to_le_bytes();
    let system_id_at = VEHICLE_STATUS
        .fields
        .iter()
        .take_while(|f| f.name != "system_id")
        .map(|f| f.ty.size() * f.len)
        .sum::<usize>();
    let mut out = Vec::new();
    let mut i = 16;
    while i + 3 <= bytes.len() {
        let size = usize::from(u16::from_le_bytes([bytes[i], bytes[i + 1]]));
        let mut m = bytes[i..i + 3 + size].to_vec();
        i += 3 + size;
        match m[2] {
            b'I' if m.windows(8).any(|w| w == b"sys_uuid") => continue,
            b'D' if m[3..5] == status_id => m[5 + system_id_at] = 0,
            _ => {}
        }
        out.push(m);
    }
    out
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn two_sitl_runs_with_the_same_seed_give_bit_identical_truth_and_another_seed_does_not() {
    let (pa, pb, pc) = (
        scripted_run("det-a", 11),
        scripted_run("det-b", 11),
        scripted_run("det-c", 12),
    );
    let (a, b, c) = (read(&pa), read(&pb), read(&pc));
    // The flight logs too, to the byte, under the same name (a fixed --log-epoch).
    let (ua, ub, uc) = (ulog_of(&pa), ulog_of(&pb), ulog_of(&pc));
    assert_eq!(ua.0, ub.0);
    assert!(ua.1.len() > 100_000, "{} bytes", ua.1.len());
    let (ma, mb, mc) = (
        without_identity(&ua.1),
        without_identity(&ub.1),
        without_identity(&uc.1),
    );
    assert!(ma.len() > 5_000, "{} messages", ma.len());
    assert!(ma == mb, "same seed, different ULog");
    assert!(ma != mc, "a different seed must change the ULog");
    let rows = a.lines().count();
    println!("{rows} rows per run");
    // Arm at 1 s, ~2 s climb, 3 s hold, ~5 s descent, 2 s to disarm: well over 10 s.
    assert!(rows > 2000, "only {rows} rows");
    assert_eq!(a, b, "same seed, different truth");
    assert_ne!(a, c, "a different seed must change the noisy flight");
    // The flight happened: the truth climbed to about 1 m.
    let t = Table::read(&scripted_run("det-a2", 11)).unwrap();
    let top = t
        .numbers("pos_d_m")
        .unwrap()
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    assert!((-1.1..-0.9).contains(&top), "highest point {top} m (NED z)");
}

#[cfg(unix)]
#[test]
fn the_unix_socket_link_flies_the_same_flight_as_tcp_bit_for_bit() {
    let tcp = read(&scripted_run("det-tcp", 13));
    let dir = out_dir("det-unix");
    let unix = read(&scripted_run_over("det-unix", 13, true));
    assert!(tcp.lines().count() > 2000);
    assert_eq!(tcp, unix, "the transport changed the flight");
    assert!(
        !dir.join("sim.sock").exists(),
        "the simulator removes its socket file"
    );
}

#[test]
fn in_process_lockstep_commands_the_same_motors_as_the_two_processes_step_for_step() {
    use autopilot::flight::commander::AutoFlight;
    use autopilot::flight::stack::StackConfig;
    use simulator::world::WorldConfig;
    use sitl::inprocess::{InProcessSpec, fly};

    let seed = 5;
    let sim_log = Table::read(&scripted_run("det-inproc", seed)).unwrap();
    let cfg = e2e::config_dir();
    let spec = InProcessSpec {
        world: WorldConfig::load(&cfg.join("world/mambo.toml"), seed).unwrap(),
        stack: StackConfig::load(&cfg.join("autopilot/mambo.toml")).unwrap(),
        flight: AutoFlight {
            arm_at_s: 1.0,
            altitude_m: 1.0,
            hold_s: 3.0,
        },
        duration_s: None,
        exit_after_landing: true,
        max_steps: 100_000,
    };
    let records = fly(&spec).unwrap();
    let t = sim_log.integers("time_us").unwrap();
    let m: Vec<Vec<f64>> = ["m1", "m2", "m3", "m4"]
        .iter()
        .map(|c| sim_log.numbers(c).unwrap())
        .collect();
    let p: Vec<Vec<f64>> = ["pos_n_m", "pos_e_m", "pos_d_m"]
        .iter()
        .map(|c| sim_log.numbers(c).unwrap())
        .collect();
    println!(
        "{} in-process steps, {} simulator rows",
        records.len(),
        t.len()
    );
    assert!(records.len() > 2000);
    // Row k of the simulator's log is the world after the k-th answer.
    assert_eq!(
        records.len(),
        t.len(),
        "the two runs flew different lengths"
    );
    for (k, r) in records.iter().enumerate() {
        assert_eq!(t[k], r.time_us + 5000, "row {k}: time");
        for i in 0..4 {
            assert_eq!(
                m[i][k].to_bits(),
                r.motor_cmd[i].to_bits(),
                "step {k} (t = {} us): motor {} differs: {} vs {}",
                r.time_us,
                i + 1,
                m[i][k],
                r.motor_cmd[i]
            );
        }
        for i in 0..3 {
            assert_eq!(
                p[i][k].to_bits(),
                r.pos_ned_m[i].to_bits(),
                "step {k}: truth"
            );
        }
    }
    let armed = records.iter().filter(|r| r.status.phase.is_armed()).count();
    assert!(
        armed > 1000,
        "the flight must actually fly: {armed} armed steps"
    );
}
