//! The flight envelope end to end, over MAVLink against the real binaries (lockstep at 20x
//! real time), judged on the simulator's truth log: a flow failure at 8 m without
//! GNSS ends in a level, gentle landing (descent <= 0.7 m/s, tilt <= 15 deg). (The flights of the envelope
//! itself are flown in process with each law in `sitl/tests/envelope.rs`, and from
//! pymavlink and MAVSDK in `gcs-scripts/tests/test_envelope.py`.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use autopilot::flight::stack::StackConfig;
use e2e::{config_dir, gcs_for, options, out_dir, start};
use sitl::flight_log::Table;
use sitl::gcs::{MavCmd, MavParamType, takeoff_params};

/// Control period of the simulator's log, s.
const DT_S: f64 = 0.005;

#[test]
fn an_optical_flow_failure_at_8_m_injected_over_mavlink_ends_in_a_level_gentle_landing() {
    let dir = out_dir("envelope-flow-kill");
    let mut o = options(3, &dir);
    // 20x real time, not as fast as the machine goes: the ground station waits on wall time,
    // and on a loaded machine the vehicle otherwise hovered on the ground for 100 s of
    // simulated time first; the weaker battery then descended at 0.73 m/s (CI, seed 3).
    o.speed = sitl::launcher::Speed::Factor(20.0);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    let cap = Duration::from_secs(60);
    gcs.heartbeat().unwrap();
    gcs.wait_until("telemetry", cap, |t| {
        t.time_boot_ms.is_some_and(|ms| ms >= 500)
    })
    .unwrap();
    let stack = StackConfig::load(&config_dir().join("autopilot/mambo.toml")).unwrap();
    let home_amsl = stack.home.alt_amsl_m;
    let int = MavParamType::MAV_PARAM_TYPE_INT32;
    gcs.param_set("SYS_FAILURE_EN", f32::from_bits(1), int)
        .unwrap();
    gcs.arm_when_ready(cap).unwrap();
    // NAV_TAKEOFF's altitude is AMSL, as PX4 reads it: 8 m above home.
    let target = (home_amsl + 8.0) as f32;
    gcs.command_accepted(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff_params(target))
        .unwrap();
    gcs.wait_until("8 m", cap, |t| t.pos_ned_m.is_some_and(|p| p[2] < -7.95))
        .unwrap();
    let up_ms = gcs.telemetry().time_boot_ms.unwrap();
    gcs.wait_until("3 s at 8 m", cap, |t| {
        t.time_boot_ms.is_some_and(|ms| ms >= up_ms + 3000)
    })
    .unwrap();
    // FAILURE_UNIT_SENSOR_OPTICAL_FLOW (5), FAILURE_TYPE_OFF (1).
    let flow_off = [5.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    gcs.command_accepted(MavCmd::MAV_CMD_INJECT_FAILURE, flow_off)
        .unwrap();
    let fail_ms = gcs.telemetry().time_boot_ms.unwrap();
    gcs.wait_until("landed and disarmed", Duration::from_secs(120), |t| {
        t.armed == Some(false)
    })
    .unwrap();
    let texts = gcs.status_texts().to_vec();
    sitl.stop().unwrap();

    let sim = Table::read(&dir.join("simulator.csv")).unwrap();
    let t: Vec<f64> = sim
        .integers("time_us")
        .unwrap()
        .iter()
        .map(|&u| u as f64 * 1e-6)
        .collect();
    let col = |name: &str| sim.numbers(name).unwrap();
    let (n, e, d) = (col("pos_n_m"), col("pos_e_m"), col("pos_d_m"));
    let (qx, qy) = (col("q_x"), col("q_y"));
    // The failure acted at the latest when the ground station heard the accepted command.
    let i0 = t
        .iter()
        .position(|&s| s >= f64::from(fail_ms) * 1e-3)
        .unwrap();
    let w = (0.2 / DT_S) as usize;
    let fastest_descent_m_s = (i0..d.len() - w)
        .map(|k| (d[k + w] - d[k]) / (w as f64 * DT_S))
        .fold(0.0, f64::max);
    // Tilt of body z from the vertical: cos = 1 − 2(qx² + qy²).
    let worst_tilt_deg = (i0..d.len())
        .map(|k| {
            (1.0 - 2.0 * (qx[k] * qx[k] + qy[k] * qy[k]))
                .clamp(-1.0, 1.0)
                .acos()
        })
        .fold(0.0, f64::max)
        .to_degrees();
    let last = d.len() - 1;
    let drift_m = (n[last] - n[i0]).hypot(e[last] - e[i0]);
    println!(
        "flow off at {:.2} s, {:.2} m up: fastest descent {fastest_descent_m_s:.2} m/s, worst \
         tilt {worst_tilt_deg:.2} deg, touchdown {drift_m:.2} m from there; texts {texts:?}",
        t[i0], -d[i0]
    );
    assert!(
        (-d[i0] - 8.0).abs() < 0.3,
        "at {} m when the flow failed",
        -d[i0]
    );
    assert!(
        texts.iter().any(|s| s.starts_with("estimate invalid")),
        "{texts:?}"
    );
    assert!(
        !texts.iter().any(|s| s.contains("gains at bound")),
        "{texts:?}"
    );
    assert!(fastest_descent_m_s <= 0.7, "{fastest_descent_m_s} m/s");
    assert!(worst_tilt_deg <= 15.0, "{worst_tilt_deg} deg");
    // Where it lands is printed, not asserted: it depends on how well the rotor drag tells
    // the velocity, and here on how long the vehicle was powered before (the lockstep run's
    // simulated time before take-off varies with the machine's load): 0.4-6.6 m seen. In
    // process, 5 s after reaching 8 m, seeds 1-6 give a median of 1.8 m
    // (sitl/tests/envelope.rs, where it is asserted).
    let _ = drift_m;
    assert!(
        d[last].abs() < 0.05,
        "on the ground at the end: {} m",
        -d[last]
    );
}
