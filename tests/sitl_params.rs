//! Parameters over MAVLink against the real binaries: a set is echoed and persists in the
//! `--params` file across a restart; a refused set echoes the unchanged value and leaves the
//! file alone. (The failsafe parameters are tested in `sitl_failsafes.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use e2e::{gcs_for, options, out_dir, start};
use sitl::gcs::{Gcs, MavParamType};
use sitl::launcher::SitlOptions;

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
