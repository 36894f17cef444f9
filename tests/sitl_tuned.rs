//! The APID set `sitl tune` wrote (`config/params/apid-tuned.params`) is loaded by the real
//! autopilot, served over MAVLink, and flies the paper's orbit mission to the end.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use autopilot::flight::stack::StackConfig;
use e2e::{config_dir, gcs_for, options, out_dir, start};
use sitl::fly_mission::fly_mission;
use sitl::missions::Mission as Scenario;

/// A copy of the shipped file in `dir` (the autopilot rewrites its file on every change).
fn tuned_copy(dir: &std::path::Path) -> std::path::PathBuf {
    let copy = dir.join("apid-tuned.params");
    std::fs::copy(config_dir().join("params/apid-tuned.params"), &copy).unwrap();
    copy
}

#[test]
fn the_autopilot_serves_the_tuned_parameters_and_flies_the_orbit_with_them() {
    let dir = out_dir("tuned");
    let file = tuned_copy(&dir);
    let mut tuned = StackConfig::load(&config_dir().join("autopilot/mambo.toml")).unwrap();
    autopilot::params::file::load(&file, &mut tuned).unwrap();
    let beta = tuned.controller_config.apid.channels.x.beta_p;
    let table4 =
        autopilot::ControllerConfig::load(&config_dir().join("controllers/table4.toml")).unwrap();
    assert!(
        (beta / table4.apid.channels.x.beta_p - 1.0).abs() > 0.01,
        "the shipped file holds a tuned, not the Table 4, learning rate"
    );

    // Served over MAVLink as loaded.
    {
        let mut o = options(11, &dir);
        o.autopilot_args
            .extend(["--params".to_string(), file.display().to_string()]);
        let mut gcs = gcs_for(&mut o);
        let _sitl = start(o);
        assert_eq!(gcs.param_read("APID_X_BETA_P").unwrap().real(), beta as f32);
        assert_eq!(gcs.param_read("CTRL_LAW").unwrap().int(), 0, "APID");
    }

    // And flown: the orbit mission from upload to disarm.
    let mut o = options(7, &dir);
    o.autopilot_args
        .extend(["--params".to_string(), file.display().to_string()]);
    let home = StackConfig::load(&config_dir().join("autopilot/mambo.toml"))
        .unwrap()
        .home;
    let r = fly_mission(Scenario::Orbit, o, &home, &dir.join("orbit"), 180.0).unwrap();
    assert!(r.mission_finished, "{r:?}");
    assert!(r.landed, "{r:?}");
    let rms = r.radius_error_rms_m.expect("reached the circle");
    eprintln!(
        "tuned orbit: radius RMS {:.1} mm, IAE {:?}",
        rms * 1e3,
        r.iae
    );
    assert!(rms <= 0.08, "radius error RMS {rms} m");
}
