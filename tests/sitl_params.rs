//! Parameters over MAVLink against the real binaries: a set is echoed and persists in the
//! `--params` file across a restart; a refused set echoes the unchanged value and leaves the
//! file alone. No lost parameters (issue 18, finding 6): a file cut short, empty or with a
//! changed value is refused at start (exit 2, naming the file) unless `--params-reset`,
//! which keeps it aside; a save keeps the file's mode and leaves a read-only file alone; a
//! stale `FILE.tmp` is removed at start. (The failsafe parameters are tested in
//! `sitl_failsafes.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use e2e::{config_dir, gcs_for, options, out_dir, start};
use sitl::gcs::{Gcs, MavParamType};
use sitl::launcher::{SitlOptions, binary, free_instance, wait_timeout};

fn with_params(o: &mut SitlOptions, file: &std::path::Path) {
    o.autopilot_stderr = file.parent().map(|d| d.join("autopilot-stderr.txt"));
    o.autopilot_args
        .extend(["--params".to_string(), file.display().to_string()]);
}

fn connected(gcs: &mut Gcs) {
    gcs.heartbeat().unwrap();
    gcs.wait_until("telemetry", Duration::from_secs(30), |t| {
        t.time_boot_ms.is_some_and(|ms| ms >= 500) && t.system_id.is_some()
    })
    .unwrap();
}

#[test]
fn a_parameter_set_over_mavlink_persists_across_a_restart_and_a_bad_one_changes_nothing() {
    let dir = out_dir("params-persist");
    let file = dir.join("params.toml");
    {
        let mut o = options(1, &dir);
        with_params(&mut o, &file);
        let mut gcs = gcs_for(&mut o);
        let sitl = start(o);
        connected(&mut gcs);
        let v = gcs
            .param_set("APID_X_BETA_P", 0.5, MavParamType::MAV_PARAM_TYPE_REAL32)
            .unwrap();
        assert_eq!(v.real(), 0.5);
        assert_eq!(v.param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
        // The file is written by a thread of its own, just after the answer.
        let deadline = Instant::now() + Duration::from_secs(10);
        let saved = loop {
            let text = std::fs::read_to_string(&file).unwrap_or_default();
            if text.contains("APID_X_BETA_P = 0.5") || Instant::now() > deadline {
                break text;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(saved.contains("APID_X_BETA_P = 0.5"), "{saved}");
        // NaN, and a REAL32 sent for an INT32: refused, the old value echoed, file as it was.
        let v = gcs
            .param_set(
                "APID_X_BETA_P",
                f32::NAN,
                MavParamType::MAV_PARAM_TYPE_REAL32,
            )
            .unwrap();
        assert_eq!(v.real(), 0.5);
        let v = gcs
            .param_set("CTRL_LAW", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32)
            .unwrap();
        assert_eq!(v.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
        assert_eq!(v.int(), 0);
        assert_eq!(std::fs::read_to_string(&file).unwrap(), saved);
        sitl.stop().unwrap();
    }
    let mut o = options(1, &dir);
    with_params(&mut o, &file);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    connected(&mut gcs);
    assert_eq!(gcs.param_read("APID_X_BETA_P").unwrap().real(), 0.5);
    sitl.stop().unwrap();
}

/// A parameter file as the autopilot saves it, with MIS_TAKEOFF_ALT = 0.75; its text.
fn saved_file(file: &std::path::Path) -> String {
    let mut c = autopilot::flight::stack::StackConfig::load(
        &config_dir().join("autopilot").join("mambo.toml"),
    )
    .unwrap();
    c.commander.takeoff_altitude_m = 0.75;
    autopilot::params::file::save(file, &c).unwrap();
    std::fs::read_to_string(file).unwrap()
}

/// Far above the start-up of a refused run (it ends before connecting to a simulator).
const DEADLINE: Duration = Duration::from_secs(60);

/// `autopilot run --params FILE` alone (no simulator: a file that loads would wait for one
/// for 2 s and end with 1); its exit code and stderr.
fn run_autopilot_alone(file: &std::path::Path, extra: &[&str]) -> (Option<i32>, String) {
    let dir = file.parent().unwrap();
    let stderr = dir.join("autopilot-stderr.txt");
    let mut child = std::process::Command::new(binary("autopilot").unwrap())
        .args(["run", "--config"])
        .arg(config_dir().join("autopilot").join("mambo.toml"))
        .args(["--instance", &free_instance().unwrap().to_string()])
        .args(["--connect-timeout", "2", "--no-ulog", "--params"])
        .arg(file)
        .args(extra)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&stderr).unwrap())
        .spawn()
        .unwrap();
    let status = wait_timeout(&mut child, "autopilot", DEADLINE)
        .unwrap()
        .expect("the autopilot kept running");
    (status.code(), std::fs::read_to_string(stderr).unwrap())
}

#[test]
fn a_cut_short_empty_or_changed_parameter_file_is_refused_at_start_with_exit_2_naming_it() {
    let dir = out_dir("params-refused");
    let file = dir.join("params.toml");
    let text = saved_file(&file);
    // Cut after the last value line: whole lines, still valid TOML, every value but the
    // record there; cut in the middle; empty; one value changed by a byte.
    let last_line = text.trim_end().rfind('\n').unwrap() + 1;
    let cases = [
        (
            "cut after the last value",
            text[..last_line].to_string(),
            "is cut short",
        ),
        (
            "cut in the middle",
            text[..text.len() / 2].to_string(),
            "is cut short",
        ),
        ("empty", String::new(), "is empty"),
        (
            "a changed value",
            text.replace("MIS_TAKEOFF_ALT = 0.75", "MIS_TAKEOFF_ALT = 0.25"),
            "is corrupt",
        ),
    ];
    for (case, bytes, why) in cases {
        std::fs::write(&file, &bytes).unwrap();
        let (code, err) = run_autopilot_alone(&file, &[]);
        assert_eq!(code, Some(2), "{case}: {err}");
        let reason = format!("{} {why}", file.display());
        assert!(err.contains(&reason), "{case}: wanted `{reason}` in: {err}");
        assert_eq!(std::fs::read_to_string(&file).unwrap(), bytes, "{case}");
    }
}

#[test]
fn params_reset_starts_with_the_defaults_and_keeps_the_refused_file_aside() {
    let dir = out_dir("params-reset");
    let file = dir.join("params.toml");
    let text = saved_file(&file);
    let cut = &text[..text.len() / 3];
    std::fs::write(&file, cut).unwrap();
    let mut o = options(1, &dir);
    with_params(&mut o, &file);
    o.autopilot_args.push("--params-reset".into());
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    connected(&mut gcs);
    // The shipped default, not the 0.75 of the refused file.
    assert_eq!(gcs.param_read("MIS_TAKEOFF_ALT").unwrap().real(), 1.0);
    sitl.stop().unwrap();
    let aside = dir.join("params.toml.bad-1");
    assert_eq!(std::fs::read_to_string(&aside).unwrap(), cut);
    let err = std::fs::read_to_string(dir.join("autopilot-stderr.txt")).unwrap();
    assert!(
        err.contains("--params-reset") && err.contains(&aside.display().to_string()),
        "{err}"
    );
    // A whole file with the defaults stands in its place.
    let mut c = autopilot::flight::stack::StackConfig::load(
        &config_dir().join("autopilot").join("mambo.toml"),
    )
    .unwrap();
    let loaded = autopilot::params::file::load_checked(&file, &mut c).unwrap();
    assert_eq!(
        loaded.integrity,
        autopilot::params::file::Integrity::Verified
    );
    assert_eq!(c.commander.takeoff_altitude_m, 1.0);
}

#[cfg(unix)]
fn mode(p: &std::path::Path) -> u32 {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::metadata(p).unwrap().permissions().mode() & 0o7777
}

#[cfg(unix)]
fn set_mode(p: &std::path::Path, m: u32) {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(m)).unwrap();
}

/// The file's text once it contains `wanted` (the saver writes just after the answer).
fn wait_for_text(file: &std::path::Path, wanted: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let text = std::fs::read_to_string(file).unwrap_or_default();
        if text.contains(wanted) || Instant::now() > deadline {
            return text;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(unix)]
#[test]
fn a_stale_tmp_is_removed_at_start_and_a_0600_file_keeps_its_mode_after_a_param_set() {
    let dir = out_dir("params-mode");
    let file = dir.join("params.toml");
    saved_file(&file);
    set_mode(&file, 0o600);
    // What a save killed between writing FILE.tmp and renaming it leaves.
    let tmp = dir.join("params.toml.tmp");
    std::fs::write(&tmp, "MIS_TAKEOFF_ALT = 0.5\n# half a fi").unwrap();
    let mut o = options(1, &dir);
    with_params(&mut o, &file);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    connected(&mut gcs);
    assert!(!tmp.exists(), "the stale {} is still there", tmp.display());
    let v = gcs
        .param_set("APID_X_BETA_P", 0.5, MavParamType::MAV_PARAM_TYPE_REAL32)
        .unwrap();
    assert_eq!(v.real(), 0.5);
    let saved = wait_for_text(&file, "APID_X_BETA_P = 0.5");
    assert!(saved.contains("APID_X_BETA_P = 0.5"), "{saved}");
    assert_eq!(mode(&file), 0o600);
    sitl.stop().unwrap();
    let err = std::fs::read_to_string(dir.join("autopilot-stderr.txt")).unwrap();
    assert!(err.contains("removed the temporary file"), "{err}");
}

#[cfg(unix)]
#[test]
fn a_read_only_parameter_file_is_left_untouched_and_a_statustext_says_so() {
    let dir = out_dir("params-read-only");
    let file = dir.join("params.toml");
    let before = saved_file(&file);
    set_mode(&file, 0o444);
    let mut o = options(1, &dir);
    with_params(&mut o, &file);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    connected(&mut gcs);
    // The set itself is applied (PX4 flies on with a write-protected card); only the file
    // is not written.
    let v = gcs
        .param_set("APID_X_BETA_P", 0.5, MavParamType::MAV_PARAM_TYPE_REAL32)
        .unwrap();
    assert_eq!(v.real(), 0.5);
    let deadline = Instant::now() + Duration::from_secs(10);
    let said = loop {
        gcs.poll(Duration::from_millis(50)).unwrap();
        let said = gcs
            .status_texts()
            .iter()
            .any(|t| t.contains("parameter file is read-only"));
        if said || Instant::now() > deadline {
            break said;
        }
    };
    assert!(said, "texts: {:?}", gcs.status_texts());
    sitl.stop().unwrap();
    assert_eq!(std::fs::read_to_string(&file).unwrap(), before);
    assert_eq!(mode(&file), 0o444);
    assert!(!dir.join("params.toml.tmp").exists());
}
