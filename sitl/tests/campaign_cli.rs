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
