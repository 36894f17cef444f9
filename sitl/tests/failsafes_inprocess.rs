//! Each failsafe in a simulated flight (world + flight stack in process, with sensor noise):
//! it triggers at the simulated time its setting says, it carries out its action, it tells
//! the operator (the STATUSTEXT the links send), HEARTBEAT's system_status shows it, and it
//! does nothing when configured off.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use autopilot::flight::commander::{Command, Phase, Refusal};
use autopilot::flight::failsafe::{BatteryAction, EstimatorAction, FenceAction, LinkLossAction};
use autopilot::flight::geofence::{Geofence, Zone};
use autopilot::flight::injection::{Mode as FailureMode, Sensor};
use autopilot::flight::navigator::{Mode, NavCommand, NavEvent};
use autopilot::flight::offboard::{LocalFrame as OffboardFrame, LocalTarget};
use autopilot::flight::stack::{FlightStack, StackConfig};
use autopilot::link::gcs::telemetry::{Snapshot, system_status};
use mavlink::dialects::common::MavState;
use sitl::inprocess::{LockstepRecord, fly_with};

mod common;

use common::sitl_config as config;

/// What a flight gave: every step, the operator's messages with their simulated time, and
/// HEARTBEAT's system_status at each message.
struct Flight {
    records: Vec<LockstepRecord>,
    texts: Vec<(f64, String)>,
    states: Vec<(f64, MavState)>,
}

impl Flight {
    fn text_time(&self, starts: &str) -> Option<f64> {
        self.texts
            .iter()
            .find(|(_, t)| t.starts_with(starts))
            .map(|(t, _)| *t)
    }

    fn at(&self, t_s: f64) -> &LockstepRecord {
        self.records
            .iter()
            .find(|r| r.time_us as f64 * 1e-6 >= t_s)
            .unwrap_or_else(|| self.records.last().expect("steps"))
    }

    fn first_mode(&self, mode: Mode) -> Option<f64> {
        self.records
            .iter()
            .find(|r| r.status.mode == mode)
            .map(|r| r.time_us as f64 * 1e-6)
    }

    fn disarmed_after(&self, t_s: f64) -> Option<f64> {
        self.records
            .iter()
            .filter(|r| r.time_us as f64 * 1e-6 > t_s)
            .find(|r| !r.status.phase.is_armed())
            .map(|r| r.time_us as f64 * 1e-6)
    }

    fn worst_state(&self) -> MavState {
        let rank = |s: MavState| s as u8;
        self.states
            .iter()
            .map(|(_, s)| *s)
            .max_by_key(|s| rank(*s))
            .unwrap_or(MavState::MAV_STATE_STANDBY)
    }
}

/// Arm at 1 s, take off to 1 m, then `script(t, stack)` each step; stop at `end_s`.
fn hover(
    stack_config: StackConfig,
    end_s: f64,
    mut script: impl FnMut(f64, &mut FlightStack),
) -> Flight {
    let (world, _) = config();
    let mut started = false;
    let mut texts = Vec::new();
    let mut states = Vec::new();
    let max_steps = (end_s / 0.005) as u64 + 1;
    let records = fly_with(world, stack_config, max_steps, |t, st, status| {
        if status.is_some() {
            for e in st.take_events() {
                if let NavEvent::Text(_, text) = e {
                    texts.push((t, text));
                    states.push((t, system_status(&Snapshot::take(st))));
                }
            }
            states.push((t, system_status(&Snapshot::take(st))));
            return t < end_s;
        }
        if !started && t >= 1.0 && st.estimate().is_valid() {
            st.command(Command::Arm).expect("arm");
            st.command(Command::Takeoff {
                altitude_m: Some(1.0),
            })
            .expect("take off");
            started = true;
        }
        if started {
            script(t, st);
        }
        true
    })
    .expect("flight");
    Flight {
        records,
        texts,
        states,
    }
}

fn height(r: &LockstepRecord) -> f64 {
    -r.pos_ned_m[2]
}

#[test]
fn a_silent_ground_station_lands_the_vehicle_after_com_dl_loss_t_simulated_seconds() {
    let (_, mut c) = config();
    c.failsafe.gcs_loss_action = LinkLossAction::Land;
    c.failsafe.gcs_loss_timeout_s = 5.0;
    // Heartbeats every simulated second until 10 s, then silence.
    let mut next = 0.0;
    let f = hover(c.clone(), 30.0, |t, st| {
        if t < 10.0 && t >= next {
            st.note_gcs_heartbeat();
            next += 1.0;
        }
    });
    let lost = f.text_time("ground station lost: Land").expect("text");
    let last_beat = next - 1.0;
    assert!(
        (lost - (last_beat + 5.0)).abs() < 0.011,
        "lost at {lost} s, last heartbeat {last_beat} s"
    );
    let land = f.first_mode(Mode::Land).expect("lands");
    assert!((land - lost).abs() < 0.011, "Land at {land} s");
    assert!(f.disarmed_after(lost).is_some(), "lands and disarms");
    assert_eq!(f.worst_state(), MavState::MAV_STATE_CRITICAL);

    // Off (NAV_DLL_ACT 0, the default): still hovering at 1 m.
    c.failsafe.gcs_loss_action = LinkLossAction::Disabled;
    let mut next = 0.0;
    let f = hover(c, 30.0, |t, st| {
        if t < 10.0 && t >= next {
            st.note_gcs_heartbeat();
            next += 1.0;
        }
    });
    assert_eq!(f.text_time("ground station lost"), None);
    let end = f.at(30.0);
    assert_eq!(end.status.phase, Phase::Hold);
    assert!((height(end) - 1.0).abs() < 0.05, "{}", height(end));
}

#[test]
fn a_draining_battery_warns_at_low_and_lands_at_critical_unless_set_to_warn_only() {
    let (_, mut c) = config();
    // 12 mA·h at about 3 A of hover: about 14 s of flight.
    c.failsafe.battery_capacity_mah = 12.0;
    c.failsafe.battery_action = BatteryAction::Land;
    let f = hover(c.clone(), 40.0, |_, _| {});
    let low = f.text_time("battery low").expect("low warning");
    let critical = f.text_time("battery critical").expect("critical");
    assert!(low < critical, "{low} {critical}");
    let at_critical = f.at(critical);
    assert!(
        at_critical.status.battery.remaining < 0.07 && at_critical.status.battery.remaining > 0.06,
        "{:?}",
        at_critical.status.battery
    );
    let land = f.first_mode(Mode::Land).expect("lands");
    assert!(
        (land - critical).abs() < 0.011,
        "Land at {land}, critical at {critical}"
    );
    assert!(f.disarmed_after(critical).is_some());
    assert_eq!(f.worst_state(), MavState::MAV_STATE_CRITICAL);

    // Warn only (COM_LOW_BAT_ACT 0, PX4's default): the texts, but it keeps hovering.
    c.failsafe.battery_action = BatteryAction::Warn;
    let f = hover(c, 25.0, |_, _| {});
    assert!(f.text_time("battery critical").is_some());
    assert_eq!(f.first_mode(Mode::Land), None);
    let end = f.at(25.0);
    assert!((height(end) - 1.0).abs() < 0.05, "{}", height(end));
}

#[test]
fn leaving_the_geofence_lands_the_vehicle_just_past_its_edge_and_no_fence_lets_it_go() {
    let (_, plain) = config();
    let fenced = |action: FenceAction| {
        let mut c = plain.clone();
        c.failsafe.fence_max_horizontal_m = 1.0;
        c.failsafe.fence_action = action;
        c
    };
    // A reposition beyond the fence is refused outright...
    let mut refused = None;
    hover(fenced(FenceAction::Land), 8.1, |t, st| {
        if (8.0..8.006).contains(&t) {
            refused = Some(st.navigate(NavCommand::Reposition {
                north_east_m: [2.0, 0.0],
                down_m: Some(-1.0),
            }));
        }
    });
    assert_eq!(refused, Some(Err(Refusal::OutsideFence)));
    // ...so fly towards 2 m with no fence and set a 1 m one on the way (a parameter set).
    let go = |action: FenceAction| {
        let mut done = false;
        move |t: f64, st: &mut FlightStack| {
            if t >= 8.0 && !done {
                done = true;
                st.navigate(NavCommand::Reposition {
                    north_east_m: [2.0, 0.0],
                    down_m: Some(-1.0),
                })
                .expect("reposition");
                st.set_config(fenced(action));
            }
        }
    };
    let f = hover(plain.clone(), 30.0, go(FenceAction::Land));
    let breach = f.text_time("geofence breached").expect("breach");
    let r = f.at(breach);
    let d = r.pos_ned_m[0].hypot(r.pos_ned_m[1]);
    assert!((0.95..1.15).contains(&d), "breach reported at {d} m");
    assert!((f.first_mode(Mode::Land).expect("lands") - breach).abs() < 0.011);
    let down = f.disarmed_after(breach).expect("disarms");
    let r = f.at(down);
    let d = r.pos_ned_m[0].hypot(r.pos_ned_m[1]);
    assert!(d < 1.5, "landed {d} m from home");
    assert_eq!(f.worst_state(), MavState::MAV_STATE_CRITICAL);

    // GF_ACTION 0: it flies on to 2 m.
    let f = hover(plain.clone(), 30.0, go(FenceAction::None));
    assert_eq!(f.text_time("geofence"), None);
    let r = f.at(30.0);
    assert!((r.pos_ned_m[0] - 2.0).abs() < 0.1, "{:?}", r.pos_ned_m);
}

#[test]
fn a_lost_imu_stops_the_motors_within_its_timeout_and_reports_an_emergency() {
    let (_, c) = config();
    let timeout = c.failsafe.imu_timeout_s;
    let f = hover(c, 15.0, |t, st| {
        if (10.0..10.006).contains(&t) {
            st.inject_failure(Sensor::Imu, FailureMode::Off);
        }
    });
    let lost = f.text_time("IMU lost").expect("text");
    assert!(
        lost >= 10.0 + timeout - 0.006 && lost < 10.0 + timeout + 0.011,
        "{lost}"
    );
    let off = f.disarmed_after(10.0).expect("motors off");
    assert!(off - lost < 0.011, "disarmed at {off}");
    // Never flown on the stale estimate: motors at zero from then on.
    assert!(
        f.records
            .iter()
            .filter(|r| r.time_us as f64 * 1e-6 > off)
            .all(|r| r.motor_cmd == [0.0; 4])
    );
    assert_eq!(f.worst_state(), MavState::MAV_STATE_EMERGENCY);
}

#[test]
fn an_invalid_estimate_lands_the_vehicle_unless_set_to_warn_only() {
    let (_, mut c) = config();
    c.failsafe.estimator_action = EstimatorAction::Land;
    let fail = |t: f64, st: &mut FlightStack| {
        if (10.0..10.006).contains(&t) {
            st.inject_failure(Sensor::Flow, FailureMode::Off);
        }
    };
    let f = hover(c.clone(), 40.0, fail);
    let invalid = f
        .records
        .iter()
        .find(|r| r.time_us > 10_000_000 && !r.status.estimate.is_valid())
        .map(|r| r.time_us as f64 * 1e-6)
        .expect("the estimate goes invalid without flow");
    let text = f.text_time("estimate invalid").expect("text");
    let timeout = c.failsafe.estimator_timeout_s;
    assert!(
        (text - (invalid + timeout)).abs() < 0.011,
        "invalid at {invalid}, text at {text}"
    );
    assert!((f.first_mode(Mode::Land).expect("lands") - text).abs() < 0.011);
    assert!(f.disarmed_after(text).is_some(), "lands and disarms");

    c.failsafe.estimator_action = EstimatorAction::Warn;
    let f = hover(c, 40.0, fail);
    assert!(f.text_time("estimate invalid").is_some());
    assert_eq!(f.first_mode(Mode::Land), None);
}

#[test]
fn a_runaway_adaptation_is_stopped_at_its_bound_and_the_hover_holds() {
    let (_, mut c) = config();
    // The wrong sign of g on the altitude channel: Eq. 31 then drives k̂p,z and k̂d,z
    // negative, and the faster the error grows the faster they fall.
    let z = &mut c.controller_config.apid.channels.z;
    z.sgn_g = -1.0;
    z.beta_p = 100.0;
    z.beta_d = 100.0;
    let f = hover(c.clone(), 20.0, |_, _| {});
    let stopped = f.text_time("APID z: gains at bound").expect("text");
    assert!(stopped < 6.0, "{stopped}");
    let worst_late = f
        .records
        .iter()
        .filter(|r| r.time_us > 8_000_000)
        .map(|r| (height(r) - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst_late < 0.05, "height off by {worst_late} m after 8 s");
    assert_eq!(f.at(20.0).status.phase, Phase::Hold);

    // Unbounded (APID_GAIN_BND 0): the same law flies away.
    c.controller_config.apid.gain_bound_factor = 0.0;
    let f = hover(c, 20.0, |_, _| {});
    assert_eq!(f.text_time("APID"), None);
    let top = f.records.iter().map(height).fold(0.0, f64::max);
    assert!(top > 5.0, "climbed only to {top} m");
}

/// Push the hovering vehicle north at 0.5 m/s with Offboard velocity setpoints (10 Hz from
/// 6 s, Offboard from 7.2 s) inside the fence plan `zones`, GF_ACTION Hold: where the
/// breach is said, and the mode after it.
fn pushed_north_through(zones: Vec<Zone>) -> (Flight, Option<f64>) {
    let (_, mut c) = config();
    c.failsafe.fence_action = FenceAction::Hold;
    let push = LocalTarget {
        vel_m_s: [Some(0.5), Some(0.0), None],
        pos_m: [None, None, Some(-1.0)],
        ..LocalTarget::default()
    };
    let mut zones = Some(zones);
    let mut next_send = 6.0;
    let mut switched = false;
    let f = hover(c, 20.0, |t, st| {
        if let Some(z) = zones.take() {
            st.set_geofence(Geofence::new(z));
        }
        if t >= next_send {
            next_send += 0.1;
            let _ = st.offboard_local(OffboardFrame::LocalNed, &push);
        }
        if t >= 7.2 && !switched {
            switched = true;
            st.navigate(NavCommand::SetMode(Mode::Offboard))
                .expect("offboard");
        }
    });
    let breach = f.text_time("geofence breached");
    (f, breach)
}

#[test]
fn pushing_the_vehicle_out_of_an_inclusion_polygon_or_into_an_exclusion_circle_holds_it() {
    let square = Zone::Polygon {
        inclusion: true,
        vertices_ne_m: vec![[-1.5, -1.5], [-1.5, 1.5], [1.5, 1.5], [1.5, -1.5]],
    };
    let circle = Zone::Circle {
        inclusion: false,
        center_ne_m: [2.5, 0.0],
        radius_m: 0.5,
    };
    for (zones, edge_m, what) in [
        (
            vec![square],
            1.5,
            "geofence breached, outside the inclusion zones: Hold",
        ),
        (
            vec![circle],
            2.0,
            "geofence breached, inside exclusion circle 1: Hold",
        ),
    ] {
        let (f, breach) = pushed_north_through(zones);
        let breach = breach.unwrap_or_else(|| panic!("no breach: {:?}", f.texts));
        assert!(f.texts.iter().any(|(_, t)| t == what), "{:?}", f.texts);
        let north = f.at(breach).pos_ned_m[0];
        // Judged on the estimate: within its error of the edge.
        assert!(
            (edge_m - 0.05..edge_m + 0.1).contains(&north),
            "{what}: said at {north} m"
        );
        let hold = f
            .records
            .iter()
            .map(|r| (r.time_us as f64 * 1e-6, r.status.mode))
            .find(|&(t, m)| t > 7.3 && m == Mode::Hold)
            .expect("holds")
            .0;
        assert!(
            hold >= breach && hold - breach < 0.011,
            "Hold at {hold} s, breach {breach} s"
        );
        // It stops: 3 s later it is within 0.5 m of where it broke the fence.
        let stopped = f.at(breach + 3.0).pos_ned_m[0];
        assert!(stopped - north < 0.5, "{what}: drifted to {stopped} m");
    }
}

#[test]
fn a_reposition_outside_an_inclusion_circle_is_refused() {
    let (_, c) = config();
    let mut answers = Vec::new();
    hover(c, 6.1, |t, st| {
        if answers.is_empty() && t >= 6.0 {
            st.set_geofence(Geofence::new(vec![Zone::Circle {
                inclusion: true,
                center_ne_m: [0.0, 0.0],
                radius_m: 2.0,
            }]));
            for north_m in [3.0, 1.0] {
                answers.push(st.navigate(NavCommand::Reposition {
                    north_east_m: [north_m, 0.0],
                    down_m: Some(-1.0),
                }));
            }
        }
    });
    assert_eq!(answers, [Err(Refusal::OutsideFence), Ok(())]);
}
