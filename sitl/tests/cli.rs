//! The `sitl` binary as a user runs it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::process::Command;

fn sitl() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sitl"));
    c.arg("--config-dir").arg(common::config_dir());
    c
}

/// A fresh folder of this test's own, removed when the guard drops.
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("sitl-cli-{name}-"))
        .tempdir()
        .expect("temp dir")
}

#[test]
fn paper_json_prints_one_object_with_the_documented_layout_and_nothing_else() {
    let out = sitl()
        .args(["paper", "--json", "--no-files"])
        .output()
        .expect("sitl runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("utf-8");
    let v: serde_json::Value =
        serde_json::from_str(text.trim()).expect("stdout is exactly one JSON value");
    assert_eq!(v["scenario"], "paper-circle");
    assert_eq!(v["plant"], "paper");
    let keys: Vec<_> = v.as_object().expect("object").keys().cloned().collect();
    let mut expected = vec!["paper_table2", "plant", "runs", "scenario"];
    expected.sort();
    let mut got = keys.clone();
    got.sort();
    assert_eq!(got, expected);
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 6);
    for r in runs {
        assert!(["apid", "sta", "tanh"].contains(&r["controller"].as_str().expect("name")));
        assert!(r["perturbed"].is_boolean());
        assert_eq!(r["diverged"], false);
        for k in ["x", "y", "z", "roll", "pitch", "yaw"] {
            assert!(r["ise"][k].as_f64().expect("ise number") >= 0.0);
            assert!(r["iae"][k].as_f64().expect("iae number") >= 0.0);
        }
        for k in ["u1", "u2", "u3", "u4"] {
            assert!(r["chatter"][k].as_f64().expect("chatter number") >= 0.0);
        }
    }
    let paper = v["paper_table2"]["runs"].as_array().expect("paper runs");
    assert_eq!(paper.len(), 6);
    let apid_clean = paper
        .iter()
        .find(|r| r["controller"] == "apid" && r["perturbed"] == false)
        .expect("apid cell");
    assert_eq!(apid_clean["ise"]["x"].as_f64(), Some(0.5969));
}

#[test]
fn paper_writes_six_csv_traces_and_ten_figures() {
    let tmp = temp_dir("files");
    // A folder `sitl paper` creates itself.
    let dir = tmp.path().join("out");
    let out = sitl()
        .args(["paper", "--out"])
        .arg(&dir)
        .output()
        .expect("sitl runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("ours | paper Table 2"), "{table}");
    let names: Vec<String> = std::fs::read_dir(&dir)
        .expect("out dir")
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect();
    assert_eq!(
        names.iter().filter(|n| n.ends_with(".csv")).count(),
        6,
        "{names:?}"
    );
    assert_eq!(
        names.iter().filter(|n| n.ends_with(".svg")).count(),
        10,
        "{names:?}"
    );
    let csv = std::fs::read_to_string(dir.join("apid_unperturbed.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 1 + 12_000);
}

#[test]
fn a_bad_parameter_file_is_a_usage_error_naming_the_key() {
    let tmp = temp_dir("badcfg");
    let dir = tmp.path();
    let good = std::fs::read_to_string(common::config_dir().join("controllers/section4.toml"))
        .expect("shipped file");
    let bad = good.replacen("k1 = 1.0", "kone = 1.0", 1);
    let path = dir.join("bad.toml");
    std::fs::write(&path, bad).expect("write");
    let out = sitl()
        .args(["paper", "--json", "--no-files", "--params"])
        .arg(&path)
        .output()
        .expect("sitl runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty(), "nothing on stdout on error");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("kone"), "{err}");
}

/// `sitl args…` exits with code 2 and says `needle` on stderr.
/// `sitl ARGS` must exit 2 at once with `needle` in its message. A command that takes the
/// arguments instead (e.g. starts a fleet) is stopped with SIGINT after 30 s, as Ctrl-C
/// stops it, and the test fails rather than waiting for it forever.
fn assert_usage_error(args: &[&str], needle: &str) {
    use std::io::Read;
    let mut child = sitl()
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("sitl runs");
    let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if std::time::Instant::now() > until {
            let pid = nix::unistd::Pid::from_raw(child.id() as i32);
            let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT);
            let _ = child.wait();
            panic!("{args:?} was not refused: still running after 30 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    assert_eq!(status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
}

#[test]
fn an_unknown_controller_name_is_a_usage_error() {
    assert_usage_error(&["run", "--controller", "pid"], "unknown controller `pid`");
}

#[test]
fn a_non_positive_noise_hold_is_a_usage_error() {
    assert_usage_error(&["paper", "--no-files", "--noise-hold=0"], "--noise-hold");
}

#[test]
fn overrides_change_the_flight_the_seed_only_the_perturbed_runs() {
    let run = |extra: &[&str]| -> serde_json::Value {
        let out = sitl()
            .args(["paper", "--json", "--no-files"])
            .args(extra)
            .output()
            .expect("sitl runs");
        assert!(out.status.success());
        serde_json::from_slice(&out.stdout).expect("json")
    };
    let base = run(&[]);
    let seeded = run(&["--seed", "42"]);
    let literal = run(&["--initial-state", "literal"]);
    // runs[0] is STA without perturbation, runs[3] STA with it.
    assert_eq!(base["runs"][0]["ise"], seeded["runs"][0]["ise"]);
    assert_ne!(base["runs"][3]["ise"], seeded["runs"][3]["ise"]);
    let y_base = base["runs"][0]["ise"]["y"].as_f64().expect("y");
    let y_lit = literal["runs"][0]["ise"]["y"].as_f64().expect("y");
    assert!(
        y_lit > 1.0 && y_base < 1e-3,
        "literal start is 1 m off the circle in y"
    );
}

#[test]
fn bench_refuses_bad_durations_and_upload_sizes_before_measuring_anything() {
    assert_usage_error(
        &["bench", "--duration", "5"],
        "--duration must be at least 20 s",
    );
    assert_usage_error(
        &["bench", "--pace-duration=-1"],
        "--pace-duration must be >= 0 s",
    );
    assert_usage_error(&["bench", "--upload-items", "1001"], "at most 1000");
    // A flag the command does not have is clap's usage error.
    assert_usage_error(&["bench", "--rotorpy"], "--rotorpy");
}

#[test]
fn up_refuses_zero_vehicles_too_many_and_instances_past_253_before_starting_anything() {
    assert_usage_error(
        &["up", "--vehicles", "0"],
        "--vehicles 0: at least one vehicle",
    );
    assert_usage_error(
        &["up", "--vehicles", "255"],
        "at most 254 vehicles from instance 0",
    );
    assert_usage_error(
        &["up", "--instance", "250", "--vehicles", "5"],
        "instances 250..=254",
    );
    assert_usage_error(
        &["up", "--instance", "65535", "--vehicles", "2"],
        "instances 65535..=65536",
    );
    assert_usage_error(
        &["up", "--vehicles", "2", "--seed", "18446744073709551615"],
        "seed overflows",
    );
    // Not a number: clap's own usage error, also exit 2.
    assert_usage_error(&["up", "--vehicles=two"], "--vehicles");
}
