//! Golden traces: every 100th step of the paper's circle (three laws, with and without the
//! §4.2 perturbation, on the paper plant) and of the in-process SITL orbit and square
//! missions (world + flight stack, sensor noise, seed 3), compared digit for digit with the
//! records committed in `sitl/tests/golden/`.
//!
//! Any numeric change of the flight code shows here. When a change is meant to move the
//! numbers, rewrite the records with `GOLDEN_UPDATE=1 cargo test -p sitl --test
//! golden_traces` and say in the commit message what moved and why.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::fmt::Write as _;
use std::path::PathBuf;

use autopilot::ControllerKind;
use sitl::harness;
use sitl::inprocess::LockstepRecord;
use sitl::missions::{self, Mission};
use sitl::paper::PlantChoice;

/// One sample in every this many control steps (5 ms each: one per 0.5 s).
const EVERY: usize = 100;

fn golden_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("golden")
        .join(format!("{name}.csv"))
}

/// Compare `text` with the committed record `name` (or rewrite it with GOLDEN_UPDATE=1).
fn check(name: &str, text: &str) {
    let path = golden_path(name);
    if std::env::var_os("GOLDEN_UPDATE").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, text).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; write it with GOLDEN_UPDATE=1 cargo test -p sitl --test golden_traces",
            path.display()
        )
    });
    if want == text {
        return;
    }
    let (mut want_lines, mut got_lines) = (want.lines(), text.lines());
    let mut line = 0;
    loop {
        line += 1;
        match (want_lines.next(), got_lines.next()) {
            (Some(w), Some(g)) if w == g => continue,
            (w, g) => panic!(
                "{name}: the flight changed at line {line} of {}\n  golden: {}\n  now:    {}\n\
                 If the change is meant, rewrite with GOLDEN_UPDATE=1 and explain it in the commit.",
                path.display(),
                w.unwrap_or("<end>"),
                g.unwrap_or("<end>")
            ),
        }
    }
}

fn push_floats(out: &mut String, values: &[f64]) {
    for v in values {
        // `{:?}` prints the shortest text that reads back to the same f64: exact.
        let _ = write!(out, ",{v:?}");
    }
}

#[test]
fn the_paper_circle_flies_the_committed_trace_for_every_law_with_and_without_perturbation() {
    let exp = common::experiment(PlantChoice::Paper, "paper-circle", "section4");
    let mut text = String::from(
        "law,perturbed,t_s,x,y,z,x_ref,y_ref,z_ref,roll,pitch,yaw,roll_ref,pitch_ref,yaw_ref,u1,u2,u3,u4\n",
    );
    for c in ControllerKind::ALL {
        for perturbed in [false, true] {
            let r = harness::run(&exp.run_spec(c, perturbed, true));
            for s in r.trace.samples.iter().step_by(EVERY) {
                let _ = write!(text, "{c},{perturbed}");
                push_floats(&mut text, &[s.t_s]);
                push_floats(&mut text, &s.pos_ned_m);
                push_floats(&mut text, &s.pos_ref_ned_m);
                push_floats(&mut text, &s.att_rad);
                push_floats(&mut text, &s.att_ref_rad);
                push_floats(&mut text, &s.u);
                text.push('\n');
            }
        }
    }
    check("paper-circle", &text);
}

fn sitl_trace(records: &[LockstepRecord]) -> String {
    let mut text = String::from(
        "time_us,phase,mode,m1,m2,m3,m4,x,y,z,x_est,y_est,z_est,yaw_est,x_ref,y_ref,z_ref,u1,u2,u3,u4\n",
    );
    for r in records.iter().step_by(EVERY).chain(records.last()) {
        let st = &r.status;
        let _ = write!(text, "{},{:?},{:?}", r.time_us, st.phase, st.mode);
        push_floats(&mut text, &r.motor_cmd);
        push_floats(&mut text, &r.pos_ned_m);
        push_floats(&mut text, &st.estimate.state.pos_ned_m);
        push_floats(&mut text, &[st.estimate.state.euler_rad[2]]);
        match st.reference {
            Some(p) => push_floats(&mut text, &p.pos_ned_m),
            None => text.push_str(",,,"),
        }
        push_floats(&mut text, &st.u);
        text.push('\n');
    }
    text
}

#[test]
fn the_sitl_orbit_mission_flies_the_committed_trace() {
    let (world, stack) = common::sitl_config();
    let rec = missions::fly_in_process(Mission::Orbit, world, stack, 120.0).expect("flight");
    check("sitl-orbit", &sitl_trace(&rec));
}

#[test]
fn the_sitl_square_mission_flies_the_committed_trace() {
    let (world, stack) = common::sitl_config();
    let rec = missions::fly_in_process(Mission::Square, world, stack, 120.0).expect("flight");
    check("sitl-square", &sitl_trace(&rec));
}

/// Take off to 1 m, DO_ORBIT one turn of 0.4 m around a point ahead, DO_REPOSITION, then
/// Return: the navigator's command paths, as a ground station drives them.
#[test]
fn the_sitl_commands_flight_flies_the_committed_trace() {
    use autopilot::flight::commander::{Command, Phase};
    use autopilot::flight::navigator::{Mode, NavCommand, OrbitRequest};
    let (world, stack) = common::sitl_config();
    let mut stage = 0;
    let mut was_armed = false;
    let mut since_s = 0.0;
    let rec = sitl::inprocess::fly_with(world, stack, 120 * 200, |t_s, st, status| {
        if let Some(status) = status {
            let armed = status.phase.is_armed();
            let done = was_armed && !armed;
            was_armed |= armed;
            return !done;
        }
        let phase = st.phase();
        match stage {
            0 if t_s >= 1.0 && st.estimate().is_valid() => {
                st.command(Command::Arm).expect("arm");
                st.command(Command::Takeoff {
                    altitude_m: Some(1.0),
                })
                .expect("take-off");
                stage = 1;
            }
            1 if phase == Phase::Hold => {
                let here = st.estimate().state.pos_ned_m;
                st.navigate(NavCommand::Orbit(OrbitRequest {
                    center_ne_m: Some([here[0] + 0.4, here[1]]),
                    down_m: None,
                    radius_m: 0.4,
                    clockwise: false,
                    speed_m_s: Some(0.4),
                    turns: Some(1.0),
                }))
                .expect("orbit");
                stage = 2;
            }
            2 if st.mode() == Mode::Hold => {
                st.navigate(NavCommand::Reposition {
                    north_east_m: [1.0, -0.5],
                    down_m: Some(-1.2),
                })
                .expect("reposition");
                since_s = t_s;
                stage = 3;
            }
            3 if t_s - since_s >= 8.0 => {
                st.navigate(NavCommand::SetMode(Mode::Return))
                    .expect("return");
                stage = 4;
            }
            _ => {}
        }
        true
    })
    .expect("flight");
    assert_eq!(stage, 4, "the script did not run to its end");
    check("sitl-commands", &sitl_trace(&rec));
}
