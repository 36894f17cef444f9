//! The paper's §4.3 flights in SITL, over MAVLink, with sensor noise: the mission is
//! uploaded, flown and landed by the two real processes. The orbit keeps its 0.5 m radius
//! (RMS ≤ 5 cm once on the circle), the square reaches every corner within its acceptance
//! radius, both end landed and disarmed, and `sitl fly orbit --json` prints the report.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use autopilot::flight::stack::StackConfig;
use e2e::{config_dir, fly_json, options, out_dir};
use sitl::fly_mission::fly_mission;
use sitl::missions::{Mission as Scenario, SQUARE_ACCEPTANCE_M};

fn home() -> autopilot::flight::guidance::HomeConfig {
    StackConfig::load(&config_dir().join("autopilot/mambo.toml"))
        .unwrap()
        .home
}

#[test]
fn the_orbit_uploaded_over_mavlink_keeps_its_radius_and_ends_landed() {
    let dir = out_dir("orbit");
    let o = options(7, &dir);
    let r = fly_mission(Scenario::Orbit, o, &home(), &dir, 180.0).unwrap();
    assert!(r.mission_finished, "{r:?}");
    assert!(r.landed, "{r:?}");
    let rms = r.radius_error_rms_m.expect("reached the circle");
    eprintln!(
        "orbit radius error RMS {:.1} mm, IAE {:?}",
        rms * 1e3,
        r.iae
    );
    assert!(rms <= 0.05, "radius error RMS {rms} m");
    // The reference leads the vehicle by the lookahead distance, so IAE x, y come out near
    // Table 5's 6.4 and 6.2 (spec/control.md 6.1): within a factor of two.
    assert!(
        (3.2..12.9).contains(&r.iae.x) && (3.1..12.4).contains(&r.iae.y),
        "{:?}",
        r.iae
    );
}

#[test]
fn the_square_uploaded_over_mavlink_reaches_every_corner_and_ends_landed() {
    let dir = out_dir("square");
    let o = options(7, &dir);
    let r = fly_mission(Scenario::Square, o, &home(), &dir, 180.0).unwrap();
    assert!(r.mission_finished, "{r:?}");
    assert!(r.landed, "{r:?}");
    let corners = r.corner_distances_m.clone().expect("corners");
    eprintln!("square corners {corners:?}");
    assert_eq!(corners.len(), 4);
    for d in corners {
        assert!(d <= SQUARE_ACCEPTANCE_M, "corner missed by {d} m");
    }
}

#[test]
fn sitl_fly_orbit_json_prints_the_report_object() {
    let v = fly_json("orbit", 3, "orbit-json");
    assert_eq!(v["scenario"], "orbit");
    assert_eq!(v["mission_finished"], true);
    assert_eq!(v["landed"], true);
    for axis in ["x", "y", "z", "roll", "pitch", "yaw"] {
        assert!(v["iae"][axis].as_f64().is_some_and(|x| x > 0.0), "{v}");
        assert!(v["paper_table5"][axis].as_f64().is_some(), "{v}");
    }
    assert_eq!(v["paper_table5"]["x"], 6.4330);
}
