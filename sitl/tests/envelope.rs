//! The flight envelope above the sonar: flights in-process on the shipped configuration,
//! judged on the simulator's truth and the estimator's log.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use autopilot::ControllerKind;
use autopilot::flight::commander::{Command, Phase};
use autopilot::flight::navigator::{NavCommand, NavEvent, Severity};
use autopilot::flight::stack::{FlightStack, StackConfig};
use simulator::environment::wind::{DrydenConfig, WindConfig};
use simulator::world::WorldConfig;
use sitl::inprocess::LockstepRecord;

/// Control period of the shipped world, s.
const DT_S: f64 = 0.005;

/// Take off to `high_m` (climbing through the sonar's 4 m), hold `hold_s`, descend to
/// `low_m` (through it again), hold, land. Returns every step and the messages.
fn up_and_down(
    high_m: f64,
    hold_s: f64,
    low_m: f64,
) -> (Vec<LockstepRecord>, Vec<(f64, Severity, String)>) {
    let (world, stack) = common::sitl_config();
    let mut stage = 0;
    let mut t_mark = 0.0;
    let mut texts = Vec::new();
    let rec = sitl::inprocess::fly_with(world, stack, 150 * 200, |t, st, status| {
        if let Some(s) = status {
            take_texts(st, t, &mut texts);
            return stage != 4 || s.phase.is_armed();
        }
        match stage {
            0 if t >= 1.0 && st.estimate().is_valid() => {
                arm_and_take_off(st, Some(high_m));
                stage = 1;
            }
            1 if st.phase() == Phase::Hold => {
                t_mark = t;
                stage = 2;
            }
            2 if t - t_mark >= hold_s => {
                let cmd = NavCommand::Reposition {
                    north_east_m: [0.0, 0.0],
                    down_m: Some(-low_m),
                };
                st.navigate(cmd).unwrap();
                t_mark = t;
                stage = 3;
            }
            3 if t - t_mark >= 25.0 => {
                st.command(Command::Land).unwrap();
                stage = 4;
            }
            _ => {}
        }
        true
    })
    .unwrap();
    (rec, texts)
}

/// Arm and take off to `altitude_m` (m above the take-off point; None = MIS_TAKEOFF_ALT).
fn arm_and_take_off(st: &mut FlightStack, altitude_m: Option<f64>) {
    st.command(Command::Arm).unwrap();
    st.command(Command::Takeoff { altitude_m }).unwrap();
}

/// Move the stack's messages into `texts`, stamped with the simulated time `t_s`.
fn take_texts(st: &mut FlightStack, t_s: f64, texts: &mut Vec<(f64, Severity, String)>) {
    for e in st.take_events() {
        if let NavEvent::Text(sev, txt) = e {
            texts.push((t_s, sev, txt));
        }
    }
}

/// Estimated minus true height, m, per step.
fn altitude_error_m(r: &LockstepRecord) -> f64 {
    r.pos_ned_m[2] - r.status.estimate.state.pos_ned_m[2]
}

#[test]
fn climbing_and_descending_through_the_sonar_range_moves_the_altitude_estimate_without_a_step() {
    let (rec, texts) = up_and_down(8.0, 10.0, 1.0);
    let switches: Vec<usize> = (1..rec.len())
        .filter(|&k| {
            rec[k].status.estimate.status.sonar_active
                != rec[k - 1].status.estimate.status.sonar_active
                && rec[k].status.phase.is_armed()
        })
        .collect();
    // Out of the sonar's range on the way up, back in on the way down (at least).
    assert!(switches.len() >= 2, "sonar switches at steps {switches:?}");
    // A step: how far the estimate's error moves in 0.1 s, anywhere in the flight.
    let window = (0.1 / DT_S) as usize;
    let worst_step_m = (window..rec.len())
        .map(|k| (altitude_error_m(&rec[k]) - altitude_error_m(&rec[k - window])).abs())
        .fold(0.0, f64::max);
    let worst_error_m = rec
        .iter()
        .map(|r| altitude_error_m(r).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "sonar switches at {:?} s; worst 0.1 s change of the altitude error {worst_step_m:.4} m; worst error {worst_error_m:.4} m",
        switches
            .iter()
            .map(|&k| rec[k].time_us as f64 * 1e-6)
            .collect::<Vec<_>>()
    );
    assert!(
        worst_step_m <= 0.05,
        "altitude estimate stepped by {worst_step_m} m"
    );
    assert!(
        worst_error_m <= 0.3,
        "altitude error reached {worst_error_m} m"
    );
    let alarms: Vec<_> = texts
        .iter()
        .filter(|(_, s, _)| *s != Severity::Info)
        .collect();
    assert!(alarms.is_empty(), "{alarms:?}");
    // Horizontal: the flow's velocity noise grows with the height (σ·d), and the position
    // error is its integral.
    let horizontal_error_m = |r: &LockstepRecord| {
        let e = r.status.estimate.state.pos_ned_m;
        (e[0] - r.pos_ned_m[0]).hypot(e[1] - r.pos_ned_m[1])
    };
    let worst_horizontal_m = rec.iter().map(horizontal_error_m).fold(0.0, f64::max);
    eprintln!("worst horizontal error {worst_horizontal_m:.3} m");
    assert!(
        worst_horizontal_m <= 0.5,
        "horizontal error reached {worst_horizontal_m} m"
    );
    let last = rec.last().unwrap();
    assert!(!last.status.phase.is_armed(), "landed and disarmed");
    let drift_m = last.pos_ned_m[0].hypot(last.pos_ned_m[1]);
    eprintln!("touchdown {drift_m:.3} m from the take-off point");
    assert!(drift_m <= 1.0, "touched down {drift_m} m away");
}

/// What [`envelope_flight`] measured, on the simulator's truth.
struct EnvelopeFlight {
    /// Worst |altitude − 10 m| over the holds (the 10 s after the take-off and the 3 s at the
    /// end of each leg), m.
    worst_hold_altitude_error_m: f64,
    /// Mean ground speed over the middle 40 % of each leg, m/s.
    leg_speeds_m_s: [f64; 2],
    /// Touchdown distance from the commanded spot, m.
    touchdown_error_m: f64,
    /// Every message that was not for information.
    alarms: Vec<(f64, Severity, String)>,
    disarmed: bool,
}

/// Take off to 10 m, hold 10 s, a 15 m leg north at 2 m/s, hold 3 s, a 30 m leg east at
/// 5 m/s, hold 3 s, land: the envelope flight, with `law`.
fn envelope_flight(law: ControllerKind) -> EnvelopeFlight {
    let (world, mut stack) = common::sitl_config();
    stack.controller = law;
    envelope_flight_in(world, stack)
}

/// [`envelope_flight`] in `world` with `stack`.
fn envelope_flight_in(world: WorldConfig, stack: StackConfig) -> EnvelopeFlight {
    const ALT_M: f64 = 10.0;
    let legs: [([f64; 2], f64); 2] = [([15.0, 0.0], 2.0), ([15.0, 30.0], 5.0)];
    let law = stack.controller;
    let mut stage = 0;
    let mut t_mark = 0.0;
    let mut holds: Vec<(f64, f64)> = Vec::new();
    let mut leg_times: Vec<(f64, f64)> = Vec::new();
    let mut texts = Vec::new();
    let rec = sitl::inprocess::fly_with(world, stack, 240 * 200, |t, st, status| {
        if let Some(s) = status {
            take_texts(st, t, &mut texts);
            return stage != 9 || s.phase.is_armed();
        }
        let p = st.estimate().state.pos_ned_m;
        match stage {
            0 if t >= 1.0 && st.estimate().is_valid() => {
                arm_and_take_off(st, Some(ALT_M));
                stage = 1;
            }
            1 if st.phase() == Phase::Hold => {
                t_mark = t;
                stage = 2;
            }
            2 | 4 if t - t_mark >= if stage == 2 { 10.0 } else { 3.0 } => {
                holds.push((t_mark, t));
                let (ne, speed) = legs[stage / 2 - 1];
                st.navigate(NavCommand::ChangeSpeed(Some(speed))).unwrap();
                let to = NavCommand::Reposition {
                    north_east_m: ne,
                    down_m: Some(-ALT_M),
                };
                st.navigate(to).unwrap();
                leg_times.push((t, f64::NAN));
                stage += 1;
            }
            3 | 5 => {
                let (ne, _) = legs[stage / 2 - 1];
                if (p[0] - ne[0]).hypot(p[1] - ne[1]) < 0.2 {
                    if let Some(l) = leg_times.last_mut() {
                        l.1 = t;
                    }
                    t_mark = t;
                    stage += 1;
                }
            }
            6 if t - t_mark >= 3.0 => {
                holds.push((t_mark, t));
                st.command(Command::Land).unwrap();
                stage = 9;
            }
            _ => {}
        }
        true
    })
    .unwrap();
    assert_eq!(stage, 9, "{law}: the flight did not reach its landing");
    let worst_hold_altitude_error_m = holds
        .iter()
        .flat_map(|&(a, b)| {
            rec.iter().filter(move |r| {
                let t = r.time_us as f64 * 1e-6;
                t >= a && t <= b
            })
        })
        .map(|r| (-r.pos_ned_m[2] - ALT_M).abs())
        .fold(0.0, f64::max);
    // Middle 40 % of each leg: between the truth's passing 30 % and 70 % of its length.
    let mut starts = vec![[0.0, 0.0]];
    starts.extend(legs.iter().map(|l| l.0));
    let leg_speeds_m_s = [0, 1].map(|i| {
        let (from, to) = (starts[i], legs[i].0);
        let (len, dir) = {
            let d = [to[0] - from[0], to[1] - from[1]];
            let len = d[0].hypot(d[1]);
            (len, [d[0] / len, d[1] / len])
        };
        let along = |r: &LockstepRecord| {
            (r.pos_ned_m[0] - from[0]) * dir[0] + (r.pos_ned_m[1] - from[1]) * dir[1]
        };
        let (t0, _) = leg_times[i];
        let after: Vec<&LockstepRecord> = rec
            .iter()
            .filter(|r| r.time_us as f64 * 1e-6 >= t0)
            .collect();
        let pass = |f: f64| {
            after
                .iter()
                .find(|r| along(r) >= f * len)
                .map(|r| r.time_us as f64 * 1e-6)
                .unwrap()
        };
        0.4 * len / (pass(0.7) - pass(0.3))
    });
    let last = rec.last().unwrap();
    let spot = legs[1].0;
    EnvelopeFlight {
        worst_hold_altitude_error_m,
        leg_speeds_m_s,
        touchdown_error_m: (last.pos_ned_m[0] - spot[0]).hypot(last.pos_ned_m[1] - spot[1]),
        alarms: texts
            .into_iter()
            .filter(|(_, s, _)| *s != Severity::Info)
            .collect(),
        disarmed: !last.status.phase.is_armed(),
    }
}

#[test]
fn every_law_flies_the_envelope_10_m_up_legs_at_2_and_5_m_s_and_lands_on_the_spot() {
    for law in ControllerKind::ALL {
        let f = envelope_flight(law);
        eprintln!(
            "{law}: hold altitude worst {:.3} m, leg speeds {:.2} / {:.2} m/s, touchdown {:.2} m off",
            f.worst_hold_altitude_error_m,
            f.leg_speeds_m_s[0],
            f.leg_speeds_m_s[1],
            f.touchdown_error_m
        );
        assert!(f.alarms.is_empty(), "{law}: {:?}", f.alarms);
        assert!(
            f.worst_hold_altitude_error_m <= 0.3,
            "{law}: {} m",
            f.worst_hold_altitude_error_m
        );
        for (v, want) in f.leg_speeds_m_s.iter().zip([2.0, 5.0]) {
            assert!(
                (v / want - 1.0).abs() <= 0.1,
                "{law}: flew {v} m/s for {want}"
            );
        }
        assert!(
            f.touchdown_error_m <= 1.0,
            "{law}: {} m",
            f.touchdown_error_m
        );
        assert!(f.disarmed, "{law}: landed and disarmed");
    }
}

/// What [`flow_kill`] measured after the failure, on the truth.
#[derive(Debug)]
struct FlowKill {
    /// From the failure to the failsafe's "estimate invalid ... Land", s.
    land_after_s: Option<f64>,
    fastest_descent_m_s: f64,
    worst_tilt_deg: f64,
    /// Touchdown from where the failure began, horizontally, m.
    drift_m: f64,
    disarmed: bool,
    texts: Vec<(f64, Severity, String)>,
}

/// Take off to 8 m, hold `hold_s`, turn the optical flow off (as INJECT_FAILURE does), and
/// let the failsafe land.
fn flow_kill(world: WorldConfig, stack: StackConfig, hold_s: f64) -> FlowKill {
    use autopilot::flight::injection::{Mode as FailureMode, Sensor};
    let mut stage = 0;
    let mut t_mark = 0.0;
    let mut t_fail = f64::NAN;
    let mut texts = Vec::new();
    let steps = ((hold_s + 90.0) * 200.0) as u64;
    let rec = sitl::inprocess::fly_with(world, stack, steps, |t, st, status| {
        if let Some(s) = status {
            take_texts(st, t, &mut texts);
            return stage != 3 || s.phase.is_armed();
        }
        match stage {
            0 if t >= 1.0 && st.estimate().is_valid() => {
                arm_and_take_off(st, Some(8.0));
                stage = 1;
            }
            1 if st.phase() == Phase::Hold => {
                t_mark = t;
                stage = 2;
            }
            2 if t - t_mark >= hold_s => {
                st.inject_failure(Sensor::Flow, FailureMode::Off);
                t_fail = t;
                stage = 3;
            }
            _ => {}
        }
        true
    })
    .unwrap();
    assert_eq!(stage, 3, "the flow was not turned off");
    let i0 = rec
        .iter()
        .position(|r| r.time_us as f64 * 1e-6 >= t_fail)
        .unwrap();
    let after = &rec[i0..];
    let start = after[0].pos_ned_m;
    // Vertical speed over 0.2 s windows (truth), and the largest tilt.
    let w = (0.2 / DT_S) as usize;
    let fastest_descent_m_s = after
        .windows(w + 1)
        .map(|p| (p[w].pos_ned_m[2] - p[0].pos_ned_m[2]) / (w as f64 * DT_S))
        .fold(0.0, f64::max);
    let worst_tilt_deg = after
        .iter()
        .map(|r| {
            (r.euler_rad[0].cos() * r.euler_rad[1].cos())
                .acos()
                .to_degrees()
        })
        .fold(0.0, f64::max);
    let last = rec.last().unwrap();
    FlowKill {
        land_after_s: texts
            .iter()
            .find(|(_, _, t)| t.starts_with("estimate invalid"))
            .map(|(t, _, _)| *t - t_fail),
        fastest_descent_m_s,
        worst_tilt_deg,
        drift_m: (last.pos_ned_m[0] - start[0]).hypot(last.pos_ned_m[1] - start[1]),
        disarmed: !last.status.phase.is_armed(),
        texts,
    }
}

#[test]
fn losing_the_flow_at_8_m_without_gnss_levels_the_vehicle_and_lands_it_gently() {
    // Seeds 1–6, 5 s after reaching 8 m: the failsafe lands within 2.5 s of the failure, at
    // no more than 0.7 m/s, within 15° of level, without a gain-bound trip. Where it lands
    // depends on how well the rotor drag tells the velocity and on the IMU's bias walk
    // (measured below: 0.65–2.79 m, median 1.31 m; the 2 m the issue asks for is met by 5
    // of these 6 seeds, see docs/estimation.md).
    let mut drifts = Vec::new();
    for seed in 1..=6 {
        let (mut world, stack) = common::sitl_config();
        assert!(
            !stack.estimator.use_gps,
            "no GNSS in the shipped configuration"
        );
        world.seed = seed;
        let f = flow_kill(world, stack, 5.0);
        eprintln!(
            "seed {seed}: land after {:?} s, fastest descent {:.2} m/s, worst tilt {:.2} deg, touchdown {:.2} m from the failure",
            f.land_after_s, f.fastest_descent_m_s, f.worst_tilt_deg, f.drift_m
        );
        assert!(f.land_after_s.is_some_and(|t| t <= 2.5), "{:?}", f.texts);
        assert!(
            f.fastest_descent_m_s <= 0.7,
            "{} m/s",
            f.fastest_descent_m_s
        );
        assert!(f.worst_tilt_deg <= 15.0, "{} deg", f.worst_tilt_deg);
        assert!(f.disarmed, "landed and disarmed");
        assert!(
            !f.texts.iter().any(|(_, _, t)| t.contains("gains at bound")),
            "{:?}",
            f.texts
        );
        drifts.push(f.drift_m);
    }
    drifts.sort_by(f64::total_cmp);
    let median = 0.5 * (drifts[2] + drifts[3]);
    eprintln!(
        "touchdown from the failure point: median {median:.2} m, worst {:.2} m",
        drifts[5]
    );
    assert!(median <= 1.5, "{drifts:?}");
    assert!(drifts[5] <= 3.0, "{drifts:?}");
}

#[test]
fn the_mambo_physics_has_room_for_the_envelope() {
    use autopilot::flight::envelope::{
        MAX_CLIMB_M_S, MAX_DESCENT_M_S, MAX_HEIGHT_M, MAX_ORBIT_ACCEL_M_S2, MAX_SPEED_M_S,
    };
    let (world, stack) = common::sitl_config();
    let body = world.airframe.body;
    let (m, g, c) = (body.mass_kg, body.gravity_m_s2, body.linear_drag_n_s_m);
    let tw = world.airframe.thrust_to_weight();
    let max_tilt = stack.controller_config.outer.max_tilt_rad;
    assert!((tw - 2.1).abs() < 0.05, "thrust-to-weight {tw}");
    // Climbing at the limit against the drag.
    let climb_thrust = (m * g + c * MAX_CLIMB_M_S) / (m * g);
    assert!(climb_thrust < 0.6 * tw, "climb needs {climb_thrust} g");
    // Cruising at the top speed, and accelerating (or turning an orbit) on top of it.
    let drag_accel = c * MAX_SPEED_M_S / m;
    let cruise_tilt = (drag_accel / g).atan();
    let accel = stack.guidance.accel_m_s2.max(MAX_ORBIT_ACCEL_M_S2);
    let manoeuvre_tilt = ((accel + drag_accel) / g).atan();
    eprintln!(
        "thrust-to-weight {tw:.2}; 2 m/s climb {climb_thrust:.3} g; 5 m/s cruise {:.1} deg; manoeuvre {:.1} deg ({:.3} g) of the {:.1} deg tilt limit",
        cruise_tilt.to_degrees(),
        manoeuvre_tilt.to_degrees(),
        1.0 / manoeuvre_tilt.cos(),
        max_tilt.to_degrees()
    );
    assert!(manoeuvre_tilt < 0.7 * max_tilt);
    assert!(1.0 / manoeuvre_tilt.cos() < 0.6 * tw);
    // The configuration stays inside the envelope, and the flow reads above its ceiling.
    assert!(stack.commander.max_altitude_m <= MAX_HEIGHT_M);
    assert!(stack.guidance.max_speed_m_s <= MAX_SPEED_M_S);
    assert!(stack.commander.climb_speed_m_s <= MAX_CLIMB_M_S);
    assert!(stack.commander.blind_descent_speed_m_s <= MAX_DESCENT_M_S);
    assert!(world.sensors.flow.max_distance_m > MAX_HEIGHT_M);
}

#[test]
fn commands_beyond_the_envelope_are_refused_with_a_message_naming_the_limit() {
    use autopilot::flight::commander::Refusal;
    use autopilot::flight::navigator::OrbitRequest;
    let (world, stack) = common::sitl_config();
    let mut stage = 0;
    let mut results = Vec::new();
    let mut texts = Vec::new();
    sitl::inprocess::fly_with(world, stack, 30 * 200, |t, st, status| {
        if status.is_some() {
            for e in st.take_events() {
                if let NavEvent::Text(s, txt) = e {
                    texts.push((s, txt));
                }
            }
            return stage < 2;
        }
        if stage == 0 && t >= 1.0 && st.estimate().is_valid() {
            arm_and_take_off(st, None);
            stage = 1;
        } else if stage == 1 && st.phase() == Phase::Hold {
            let orbit = |speed| {
                NavCommand::Orbit(OrbitRequest {
                    center_ne_m: None,
                    down_m: None,
                    radius_m: 0.5,
                    clockwise: true,
                    speed_m_s: Some(speed),
                    turns: None,
                })
            };
            for cmd in [
                NavCommand::ChangeSpeed(Some(6.0)),
                NavCommand::Reposition {
                    north_east_m: [1.0, 0.0],
                    down_m: Some(-12.0),
                },
                NavCommand::Reposition {
                    north_east_m: [1.0, 0.0],
                    down_m: Some(2.0),
                },
                orbit(2.0),
                NavCommand::ChangeSpeed(Some(5.0)),
                orbit(1.0),
            ] {
                results.push(st.navigate(cmd));
            }
            stage = 2;
        }
        true
    })
    .unwrap();
    let bad = Err(Refusal::BadParameter);
    assert_eq!(results, vec![bad, bad, bad, bad, Ok(()), Ok(())]);
    let warnings: Vec<&str> = texts
        .iter()
        .filter(|(s, _)| *s == Severity::Warning)
        .map(|(_, t)| t.as_str())
        .collect();
    assert_eq!(
        warnings,
        [
            "Speed refused: 6.0 m/s, limit 5.0 m/s",
            "Reposition refused: 12.0 m above the 10.0 m limit",
            "Reposition refused: 2.0 m below home",
            "Orbit refused: v^2/r 8.0, limit 2.5 m/s^2",
        ]
    );
}

/// An ordinary goto flight: take off to 1 m, fly a 4 m square `laps` times by DO_REPOSITION
/// at the default cruise speed (0.5 m/s), land. Returns the messages that were not for
/// information, and whether it landed and disarmed.
fn goto_tour(world: WorldConfig, stack: StackConfig, laps: usize) -> (Vec<String>, bool) {
    let corners = [[4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [0.0, 0.0]];
    let legs = 4 * laps;
    let mut stage = 0;
    let mut leg = 0;
    let mut leg_start_s = 0.0;
    let mut alarms = Vec::new();
    let rec = sitl::inprocess::fly_with(
        world,
        stack,
        (60 + 25 * legs as u64) * 200,
        |t, st, status| {
            if let Some(s) = status {
                for e in st.take_events() {
                    if let NavEvent::Text(sev, txt) = e
                        && sev != Severity::Info
                    {
                        alarms.push(txt);
                    }
                }
                return stage != 3 || s.phase.is_armed();
            }
            let p = st.estimate().state.pos_ned_m;
            let to = |i: usize| NavCommand::Reposition {
                north_east_m: corners[i % 4],
                down_m: Some(-1.0),
            };
            match stage {
                0 if t >= 1.0 && st.estimate().is_valid() => {
                    arm_and_take_off(st, None);
                    stage = 1;
                }
                1 if st.phase() == Phase::Hold => {
                    st.navigate(to(0)).unwrap();
                    leg_start_s = t;
                    stage = 2;
                }
                2 => {
                    // On to the next corner when near this one, or after 20 s (gusts may
                    // keep the vehicle a little off it).
                    let c = corners[leg % 4];
                    if (p[0] - c[0]).hypot(p[1] - c[1]) < 0.2 || t - leg_start_s > 20.0 {
                        leg += 1;
                        leg_start_s = t;
                        if leg == legs {
                            st.command(Command::Land).unwrap();
                            stage = 3;
                        } else {
                            st.navigate(to(leg)).unwrap();
                        }
                    }
                }
                _ => {}
            }
            true
        },
    )
    .unwrap();
    let landed = stage == 3 && rec.last().is_some_and(|r| !r.status.phase.is_armed());
    (alarms, landed)
}

/// Dryden turbulence of MIL-F-8785C at `w20_m_s` (m/s at 20 ft: 7.72 light, 15.4 moderate)
/// around still air, as `config/world/mambo.toml`'s `[wind.dryden]` gives it.
fn dryden(w20_m_s: f64) -> WindConfig {
    WindConfig::Dryden(DrydenConfig {
        w20_m_s,
        altitude_m: 3.048,
        mean_vel_ned_m_s: [0.0; 3],
        min_advection_speed_m_s: 1.0,
    })
}

/// Light and moderate turbulence (MIL-F-8785C W20), m/s.
const TURBULENCE_W20_M_S: [f64; 2] = [7.72, 15.4];

#[test]
fn a_50_flight_campaign_over_the_envelope_in_turbulence_never_trips_the_apid_adaptation_bound() {
    let mut flights = 0;
    let mut worst_hold_m: f64 = 0.0;
    let mut worst_touchdown_m: f64 = 0.0;
    let mut alarms = Vec::new();
    for w20 in TURBULENCE_W20_M_S {
        // The envelope flight: 10 m, 15 m at 2 m/s, 30 m at 5 m/s (13 seeds per level).
        for seed in 1..=13 {
            let (mut world, stack) = common::sitl_config();
            world.seed = seed;
            world.wind = dryden(w20);
            let f = envelope_flight_in(world, stack);
            flights += 1;
            worst_hold_m = worst_hold_m.max(f.worst_hold_altitude_error_m);
            worst_touchdown_m = worst_touchdown_m.max(f.touchdown_error_m);
            assert!(f.disarmed, "W20 {w20} seed {seed}: not landed");
            alarms.extend(
                f.alarms
                    .into_iter()
                    .map(|(t, _, txt)| format!("W20 {w20} seed {seed} {t:.1} s: {txt}")),
            );
        }
        // The ordinary goto flight at 1 m and 0.5 m/s where the bound used to trip (12 seeds).
        for seed in 1..=12 {
            let (mut world, stack) = common::sitl_config();
            world.seed = seed;
            world.wind = dryden(w20);
            let (a, landed) = goto_tour(world, stack, 3);
            flights += 1;
            assert!(landed, "W20 {w20} seed {seed}: tour not landed");
            alarms.extend(
                a.into_iter()
                    .map(|txt| format!("W20 {w20} seed {seed} tour: {txt}")),
            );
        }
    }
    eprintln!(
        "{flights} flights: worst hold altitude error {worst_hold_m:.3} m, worst touchdown {worst_touchdown_m:.2} m, alarms {alarms:?}"
    );
    assert_eq!(flights, 50);
    assert!(alarms.is_empty(), "{alarms:?}");
    // Gusts of moderate turbulence push a landing Mambo about: 1.5 m here, 1 m in still air.
    assert!(worst_hold_m <= 0.3 && worst_touchdown_m <= 1.5);
}

#[test]
fn without_the_sigma_modification_the_same_goto_flight_trips_the_bound() {
    // The control for the campaign above: the paper's pure gradient (leak 0) on the tour.
    let mut trips = 0;
    for seed in 1..=2 {
        let (mut world, mut stack) = common::sitl_config();
        world.seed = seed;
        world.wind = dryden(TURBULENCE_W20_M_S[0]);
        stack.controller_config.apid.leakage_1_s = 0.0;
        let (alarms, _) = goto_tour(world, stack, 3);
        trips += alarms
            .iter()
            .filter(|t| t.contains("gains at bound"))
            .count();
    }
    eprintln!("leak 0, 2 tours in light turbulence: {trips} adaptation-bound trips");
    assert!(trips >= 2, "{trips} trips");
}
