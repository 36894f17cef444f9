//! `sitl campaign` and `sitl tune` as a user runs them.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn sitl() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sitl"));
    c.arg("--config-dir").arg(common::config_dir());
    c
}

/// A fresh folder of this test's own, removed when the guard drops.
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("sitl-campaign-{name}-"))
        .tempdir()
        .expect("temp dir")
}

fn run(args: &[&str]) -> Output {
    let out = sitl().args(args).output().expect("sitl runs");
    assert!(
        out.status.success(),
        "sitl {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn path(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

const SMALL: [&str; 6] = [
    "campaign",
    "--flights",
    "9",
    "--duration",
    "3",
    "--no-plots",
];

#[test]
fn two_shards_merged_from_their_files_give_the_unsharded_summary_byte_for_byte() {
    let tmp = temp_dir("shards");
    let dir = tmp.path();
    let (whole, a, b, merged) = (
        dir.join("whole"),
        dir.join("a"),
        dir.join("b"),
        dir.join("merged"),
    );
    run(&[&SMALL[..], &["--out", path(&whole)]].concat());
    run(&[&SMALL[..], &["--shard", "1/2", "--out", path(&a)]].concat());
    run(&[&SMALL[..], &["--shard", "2/2", "--out", path(&b)]].concat());
    let (fa, fb) = (a.join("flights-1-of-2.json"), b.join("flights-2-of-2.json"));
    run(&[
        "campaign",
        "--no-plots",
        "--merge",
        path(&fb),
        path(&fa),
        "--out",
        path(&merged),
    ]);
    for f in ["summary.json", "flights.json"] {
        let w = std::fs::read(whole.join(f)).unwrap();
        let m = std::fs::read(merged.join(f)).unwrap();
        assert!(!w.is_empty());
        assert!(
            w == m,
            "{f} of the merged shards differs from the unsharded one"
        );
    }
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("flights.json")).unwrap()).unwrap();
    assert_eq!(v["flights"].as_array().unwrap().len(), 9);
}

#[test]
fn the_summary_answers_per_error_level_and_the_figures_are_written() {
    let tmp = temp_dir("summary");
    let dir = tmp.path();
    let out = run(&[
        "campaign",
        "--flights",
        "6",
        "--duration",
        "2",
        "--levels",
        "0.5,1.0",
        "--json",
        "--out",
        path(dir),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8(out.stdout).unwrap().trim()).unwrap();
    let levels = v["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 2);
    assert_eq!(levels[0]["mass_inertia_level"], 0.5);
    assert_eq!(levels[1]["mass_inertia_level"], 1.0);
    for l in levels {
        let laws = l["laws"].as_array().unwrap();
        assert_eq!(laws.len(), 3);
        let flown: u64 = laws.iter().map(|x| x["flights"].as_u64().unwrap()).sum();
        assert_eq!(flown, 3, "each level has one draw flown by the three laws");
        for law in laws {
            let grounded = law["grounded"].as_u64().unwrap();
            assert!(grounded <= law["flights"].as_u64().unwrap(), "{law}");
        }
    }
    let answer = v["answer"].as_array().unwrap();
    assert_eq!(answer.len(), 2);
    assert!(answer[0].as_str().unwrap().contains("±50 %"));
    assert!(answer[1].as_str().unwrap().contains("±100 %"));
    for f in ["campaign_iae_box.svg", "campaign_worst_traces.svg"] {
        let text = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(text.contains("<svg"), "{f}");
    }
}

fn usage_error(args: &[&str], needle: &str) {
    let out = sitl().args(args).output().expect("sitl runs");
    assert_eq!(out.status.code(), Some(2), "{args:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(needle), "{args:?}: {err}");
}

#[test]
fn bad_campaign_settings_are_usage_errors_naming_the_problem() {
    let tmp = temp_dir("bad");
    let dir = tmp.path();
    let o = path(dir);
    usage_error(&["campaign", "--shard", "3/2", "--out", o], "--shard `3/2`");
    usage_error(&["campaign", "--levels", "1.5", "--out", o], "level 1.5");
    usage_error(&["campaign", "--flights", "0", "--out", o], "--flights");
    usage_error(
        &["campaign", "--winds", "storm", "--out", o],
        "unknown wind",
    );
    run(&[&SMALL[..], &["--shard", "1/2", "--out", o]].concat());
    usage_error(
        &[
            "campaign",
            "--merge",
            path(&dir.join("flights-1-of-2.json")),
            "--out",
            o,
        ],
        "shard 2/2 is missing",
    );
}

#[test]
fn tune_never_worsens_the_training_cost_and_writes_a_file_the_autopilot_loads() {
    let tmp = temp_dir("tune");
    let dir = tmp.path();
    let out = run(&[
        "tune",
        "--iterations",
        "3",
        "--train-flights",
        "2",
        "--held-out-flights",
        "2",
        "--duration",
        "6",
        "--out",
        path(dir),
    ]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("held-out campaign"), "{text}");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("tune.json")).unwrap()).unwrap();
    let start = v["train"]["start_cost"].as_f64().unwrap();
    let best = v["train"]["best_cost"].as_f64().unwrap();
    assert!(best <= start, "{best} > {start}");
    assert!(v["evaluations"].as_u64().unwrap() >= 9);
    // The autopilot's own loader accepts the parameter file, and it selects APID with the
    // tuned learning rates.
    let cfg = common::config_dir();
    let mut stack =
        autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot/mambo.toml")).unwrap();
    let n = autopilot::params::file::load(&dir.join("apid-tuned.params"), &mut stack).unwrap();
    assert!(n > 60, "{n} parameters");
    assert_eq!(stack.controller, autopilot::ControllerKind::Apid);
    let theta: Vec<f64> = v["theta_log2"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    let table4 = autopilot::ControllerConfig::load(&cfg.join("controllers/table4.toml")).unwrap();
    let want = table4.apid.channels.x.beta_p * 2f64.powf(theta[0]);
    let got = stack.controller_config.apid.channels.x.beta_p;
    assert!((got - want).abs() <= 1e-12 * want.abs(), "{got} vs {want}");
    // The TOML set loads as a parameter set for `sitl paper/run/campaign --params`.
    autopilot::ControllerConfig::load(&dir.join("apid-tuned.toml")).unwrap();
}

/// A small full-stack campaign: APID on the orbit mission, ±25 % mass/inertia, 5 % motor
/// spread, still air or a gust.
const FULL: [&str; 13] = [
    "campaign",
    "--stack",
    "full",
    "--flights",
    "4",
    "--controllers",
    "apid",
    "--levels",
    "0.25",
    "--motor-spread",
    "0.05",
    "--winds",
    "none,gust",
];

#[test]
fn a_full_stack_campaign_flies_the_orbit_mission_and_its_shards_merge_to_the_unsharded_run_byte_for_byte()
 {
    let tmp = temp_dir("full");
    let dir = tmp.path();
    let (whole, a, b, merged) = (
        dir.join("whole"),
        dir.join("a"),
        dir.join("b"),
        dir.join("merged"),
    );
    // On one thread here, on all cores in the shards (each flight in another process).
    run(&[&FULL[..], &["--threads", "1", "--out", path(&whole)]].concat());
    run(&[&FULL[..], &["--shard", "1/2", "--out", path(&a)]].concat());
    run(&[&FULL[..], &["--shard", "2/2", "--out", path(&b)]].concat());
    let (fa, fb) = (a.join("flights-1-of-2.json"), b.join("flights-2-of-2.json"));
    run(&[
        "campaign",
        "--merge",
        path(&fa),
        path(&fb),
        "--out",
        path(&merged),
    ]);
    for f in ["summary.json", "flights.json"] {
        let w = std::fs::read(whole.join(f)).unwrap();
        assert!(
            w == std::fs::read(merged.join(f)).unwrap(),
            "{f} of the merged shards differs"
        );
    }
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("flights.json")).unwrap()).unwrap();
    assert_eq!(v["campaign"]["stack"], "full");
    assert_eq!(v["campaign"]["scenario"], "orbit");
    let flights = v["flights"].as_array().unwrap();
    assert_eq!(flights.len(), 4);
    for f in flights {
        // Each flew the whole mission: taken off, on the circle within a few centimetres,
        // landed, with the IAE of a 60 s orbit (Table 5 has 13.8 m s on x + y + z).
        let m = &f["mission"];
        assert_eq!(m["finished"], true, "{f}");
        assert_eq!(m["landed"], true, "{f}");
        let rms = m["orbit_radius_rms_m"].as_f64().unwrap();
        assert!(rms > 0.0 && rms < 0.1, "radius error RMS {rms} m");
        let iae = f["iae_pos"].as_f64().unwrap();
        assert!(iae > 5.0 && iae < 30.0, "IAE x+y+z {iae} m s");
        let t = f["t_end_s"].as_f64().unwrap();
        assert!(t > 40.0 && t < 100.0, "ended at {t} s");
    }
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("summary.json")).unwrap()).unwrap();
    let law = &s["levels"][0]["laws"][0];
    assert_eq!(law["missions_unfinished"], 0);
    assert!(law["orbit_radius_rms"]["median"].as_f64().unwrap() > 0.0);
}

#[test]
fn full_stack_settings_that_do_not_apply_are_usage_errors() {
    let tmp = temp_dir("full-bad");
    let o = path(tmp.path());
    let full = ["campaign", "--stack", "full", "--out", o];
    usage_error(
        &[&full[..], &["--noise-levels", "0,1"]].concat(),
        "--noise-levels",
    );
    usage_error(
        &[&full[..], &["--plant", "paper"]].concat(),
        "--plant must be mambo",
    );
    usage_error(
        &[&full[..], &["--paper-perturbation"]].concat(),
        "Section 4.2",
    );
    usage_error(
        &[&full[..], &["--scenario", "paper-square"]].concat(),
        "--scenario",
    );
}

#[test]
fn tune_on_the_full_stack_writes_a_parameter_file_the_autopilot_loads() {
    let tmp = temp_dir("tune-full");
    let dir = tmp.path();
    let out = run(&[
        "tune",
        "--stack",
        "full",
        "--iterations",
        "1",
        "--train-flights",
        "1",
        "--held-out-flights",
        "1",
        "--winds",
        "none",
        // The mission lands after about 56 s: a set that has not landed by 70 s failed.
        "--duration",
        "70",
        "--out",
        path(dir),
    ]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("full-stack orbit mission"), "{text}");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("tune.json")).unwrap()).unwrap();
    assert_eq!(v["stack"], "full");
    let start = v["train"]["start_cost"].as_f64().unwrap();
    let best = v["train"]["best_cost"].as_f64().unwrap();
    // Table 4 flies the mission to the end (about 2: IAE / 11 m s + radius RMS / 30 mm).
    assert!(start > 0.5 && start < 10.0, "start cost {start}");
    assert!(best <= start, "{best} > {start}");
    let cfg = common::config_dir();
    let mut stack =
        autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot/mambo.toml")).unwrap();
    let n = autopilot::params::file::load(&dir.join("apid-tuned.params"), &mut stack).unwrap();
    assert!(n > 60, "{n} parameters");
    assert_eq!(stack.controller, autopilot::ControllerKind::Apid);
}
