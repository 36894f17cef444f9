//! The autopilot binary's command line: bad flags and files are exit code 2 with a message
//! naming the problem; a missing simulator is reported once the connect timeout expires.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;
use std::time::{Duration, Instant};

fn autopilot() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_autopilot"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    c
}

fn run(args: &[&str]) -> (Option<i32>, String) {
    let out = autopilot().args(args).output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_flags_are_usage_errors_naming_the_flag() {
    let (code, err) = run(&["run", "--stall-timeout=-1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("stall-timeout"), "{err}");
    let (code, err) = run(&["run", "--sim", "udp:127.0.0.1:4560"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("tcp:HOST:PORT"), "{err}");
    let (code, err) = run(&["run", "--controller", "pid"]);
    assert_eq!(code, Some(2), "{err}");
    let (code, err) = run(&["run", "--auto-takeoff", "50"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("auto-takeoff"), "{err}");
}

#[test]
fn a_bad_config_key_is_a_usage_error_naming_the_key() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ap-cli");
    std::fs::create_dir_all(&dir).unwrap();
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../config");
    let text = std::fs::read_to_string(format!("{root}/autopilot/mambo.toml"))
        .unwrap()
        .replace("../controllers/", &format!("{root}/controllers/"))
        .replace(
            "nominal-mambo.toml",
            &format!("{root}/autopilot/nominal-mambo.toml"),
        )
        .replace("descent_speed_m_s = 0.2", "descent_speed_m_s = -0.2");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    let (code, err) = run(&["run", "--config", bad.to_str().unwrap()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("commander.descent_speed_m_s"), "{err}");
}

#[test]
fn no_simulator_is_reported_after_the_connect_timeout() {
    // Port 1: nobody listens there (and, unlike a port of the ephemeral range, the
    // connecting socket can never be handed the same number and connect to itself).
    let port = 1;
    let start = Instant::now();
    let (code, err) = run(&[
        "run",
        "--sim",
        &format!("tcp:127.0.0.1:{port}"),
        // Port 0: the links bind whatever port the OS gives (nobody talks to them here).
        "--gcs-port",
        "0",
        "--api-port",
        "0",
        "--connect-timeout",
        "0.5",
    ]);
    let took = start.elapsed();
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("no simulator"), "{err}");
    assert!(took < Duration::from_secs(10), "took {took:?}");
}
