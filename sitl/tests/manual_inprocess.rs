//! Manual control in process: the flight stack fed MANUAL_CONTROL sticks as the link decodes
//! them, at 20 Hz on simulated time, in Position, Altitude and Stabilized; judged on the
//! simulator's truth.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use autopilot::ControllerKind;
use autopilot::flight::commander::{Command, Refusal};
use autopilot::flight::manual::Sticks;
use autopilot::flight::navigator::{Mode, NavCommand, NavEvent};
use autopilot::flight::stack::FlightStack;

/// Stick period, s (MAVSDK's manual-control example sends at about 20 Hz).
const PERIOD_S: f64 = 0.05;

#[derive(Debug, Default)]
struct Flight {
    /// Selecting Position mode before any stick came.
    mode_without_sticks: Option<Result<(), Refusal>>,
    /// (time after the manual mode began, truth position, truth velocity) every step.
    trace: Vec<(f64, [f64; 3], [f64; 3])>,
    texts: Vec<String>,
    mode_at_end: Option<Mode>,
    /// Height (m) above the take-off point when the manual mode began.
    start_height_m: f64,
}

/// Take off with the Takeoff mode to its 1 m (MAVSDK's example: arm, takeoff), switch to
/// `mode` with the sticks `sticks(t)` (t from the switch) sent from before the switch until
/// `stop_s`, and run to `end_s`.
fn fly(
    law: ControllerKind,
    mode: Mode,
    sticks: impl Fn(f64) -> Sticks,
    stop_s: f64,
    end_s: f64,
) -> Flight {
    let (world, mut stack) = common::sitl_config();
    stack.controller = law;
    let mut f = Flight::default();
    let mut armed = false;
    let mut switched_at: Option<f64> = None;
    let mut took_off_at: Option<f64> = None;
    let mut next_send = 0.0;
    let steps = ((end_s + 30.0) / 0.005) as u64;
    let records =
        sitl::inprocess::fly_with(world, stack, steps, |t, st: &mut FlightStack, status| {
            if status.is_some() {
                for e in st.take_events() {
                    if let NavEvent::Text(_, text) = e {
                        f.texts.push(text);
                    }
                }
                return switched_at.is_none_or(|t0| t - t0 < end_s);
            }
            if !armed {
                if t >= 1.0 && st.estimate().is_valid() {
                    f.mode_without_sticks = Some(st.navigate(NavCommand::SetMode(mode)));
                    st.navigate(NavCommand::SetMode(Mode::Hold)).unwrap();
                    st.command(Command::Arm).unwrap();
                    st.navigate(NavCommand::SetMode(Mode::Takeoff)).unwrap();
                    armed = true;
                }
                return true;
            }
            if took_off_at.is_none() && st.mode() == Mode::Hold {
                took_off_at = Some(t);
            }
            let rel = switched_at.map_or(0.0, |t0| t - t0);
            if took_off_at.is_some() && t >= next_send && switched_at.is_none_or(|_| rel < stop_s) {
                next_send = t + PERIOD_S;
                st.manual_control(sticks(rel));
            }
            if switched_at.is_none() && took_off_at.is_some_and(|t1| t - t1 >= 1.0) {
                st.navigate(NavCommand::SetMode(mode)).unwrap();
                switched_at = Some(t);
                f.start_height_m = -st.estimate().state.pos_ned_m[2];
            }
            f.mode_at_end = Some(st.mode());
            true
        })
        .unwrap();
    let pts: Vec<(f64, [f64; 3])> = records
        .iter()
        .filter_map(|r| {
            let t = r.time_us as f64 * 1e-6;
            switched_at
                .filter(|t0| t >= *t0)
                .map(|t0| (t - t0, r.pos_ned_m))
        })
        .collect();
    // Truth velocity: the central difference over 0.1 s.
    const HALF: usize = 10;
    for k in HALF..pts.len().saturating_sub(HALF) {
        let (a, b) = (pts[k - HALF], pts[k + HALF]);
        let v = [0, 1, 2].map(|i| (b.1[i] - a.1[i]) / (b.0 - a.0));
        f.trace.push((pts[k].0, pts[k].1, v));
    }
    f
}

fn centred() -> Sticks {
    Sticks::default()
}

/// Worst horizontal distance from where the vehicle was at `a` over [a, b], m.
fn worst_drift_m(f: &Flight, a: f64, b: f64) -> f64 {
    let w: Vec<_> = f
        .trace
        .iter()
        .filter(|(t, ..)| *t >= a && *t <= b)
        .collect();
    let p0 = w[0].1;
    w.iter()
        .map(|(_, p, _)| (p[0] - p0[0]).hypot(p[1] - p0[1]).hypot(p[2] - p0[2]))
        .fold(0.0, f64::max)
}

#[test]
fn position_mode_holds_with_centred_sticks_flies_forward_at_most_the_manual_speed_and_brakes() {
    // 10 s centred, 6 s full forward, then centred again.
    let sticks = |t: f64| {
        if (10.0..16.0).contains(&t) {
            Sticks {
                pitch: 1.0,
                ..Sticks::default()
            }
        } else {
            centred()
        }
    };
    for law in [
        ControllerKind::Apid,
        ControllerKind::Sta,
        ControllerKind::Tanh,
    ] {
        let f = fly(law, Mode::Position, sticks, 30.0, 30.0);
        assert_eq!(
            f.mode_without_sticks,
            Some(Err(Refusal::NoManualInput)),
            "{law}"
        );
        assert!(
            f.texts
                .iter()
                .any(|t| t == "Position mode refused: no manual control"),
            "{law}: {:?}",
            f.texts
        );
        let hold = worst_drift_m(&f, 0.0, 10.0);
        let top = f
            .trace
            .iter()
            .filter(|(t, ..)| (10.0..16.5).contains(t))
            .map(|(_, _, v)| v[0].hypot(v[1]))
            .fold(0.0, f64::max);
        let forward: Vec<_> = f
            .trace
            .iter()
            .filter(|(t, ..)| (13.0..16.0).contains(t))
            .collect();
        let mean_north = forward.iter().map(|(_, _, v)| v[0]).sum::<f64>() / forward.len() as f64;
        let stopped = f
            .trace
            .iter()
            .filter(|(t, ..)| (20.0..30.0).contains(t))
            .map(|(_, _, v)| v[0].hypot(v[1]))
            .fold(0.0, f64::max);
        let after = worst_drift_m(&f, 20.0, 30.0);
        // Where it first stopped after the release, and how far it moved from there.
        let stop_t = f
            .trace
            .iter()
            .find(|(t, _, v)| *t > 16.0 && v[0].hypot(v[1]) < 0.1)
            .map_or(30.0, |(t, ..)| *t);
        let back = worst_drift_m(&f, stop_t, 30.0);
        eprintln!(
            "{law}: Position: centred drift {hold:.3} m over 10 s, full forward mean {mean_north:.2} m/s (peak {top:.2}), after release speed <= {stopped:.3} m/s, drift {after:.3} m; stopped {:.2} s after the release, then within {back:.3} m",
            stop_t - 16.0
        );
        assert!(hold <= 0.3, "{law}: {hold} m");
        let limit = 2.0; // MPC_VEL_MANUAL's default
        assert!(top <= 1.05 * limit, "{law}: {top} m/s");
        assert!(mean_north >= 0.8 * limit, "{law}: {mean_north} m/s");
        assert!(
            stopped <= 0.1 && after <= 0.3,
            "{law}: {stopped} m/s, {after} m"
        );
        assert_eq!(f.mode_at_end, Some(Mode::Position), "{law}");
    }
}

#[test]
fn losing_manual_control_in_position_mode_returns_after_com_rc_loss_t() {
    let f = fly(
        ControllerKind::Apid,
        Mode::Position,
        |_| centred(),
        5.0,
        12.0,
    );
    assert!(
        f.texts
            .iter()
            .any(|t| t.starts_with("manual control lost for 0.5 s: Return")),
        "{:?}",
        f.texts
    );
    assert_ne!(f.mode_at_end, Some(Mode::Position));
}

#[test]
fn altitude_mode_tilts_with_the_sticks_and_holds_the_height() {
    // 1.5 s of half-right stick, then centred; the throttle centred throughout.
    let sticks = |t: f64| {
        if (2.0..3.5).contains(&t) {
            Sticks {
                roll: 0.5,
                ..Sticks::default()
            }
        } else {
            centred()
        }
    };
    let f = fly(ControllerKind::Apid, Mode::Altitude, sticks, 15.0, 15.0);
    let z0 = f.trace[0].1[2];
    let worst_z = f
        .trace
        .iter()
        .map(|(_, p, _)| (p[2] - z0).abs())
        .fold(0.0, f64::max);
    let east = f
        .trace
        .iter()
        .filter(|(t, ..)| (3.0..3.5).contains(t))
        .map(|(_, _, v)| v[1])
        .fold(f64::NEG_INFINITY, f64::max);
    eprintln!(
        "Altitude: height held within {worst_z:.3} m, east speed {east:.2} m/s after 1.5 s of half-right stick"
    );
    assert!(worst_z <= 0.2, "{worst_z} m");
    assert!(east > 0.5, "{east} m/s");
    assert_eq!(f.mode_at_end, Some(Mode::Altitude));
}

#[test]
fn stabilized_mode_hovers_at_centred_throttle_and_climbs_with_more() {
    // Centred for 3 s, then 0.5 s of 0.2 throttle: Stabilized holds no height, so the climb
    // rate it gives stays (the thrust curve predicts 2.2 m/s² for 0.5 s: 1.1 m/s).
    let sticks = |t: f64| Sticks {
        throttle: if (3.0..3.5).contains(&t) { 0.2 } else { 0.0 },
        ..Sticks::default()
    };
    let f = fly(ControllerKind::Apid, Mode::Stabilized, sticks, 5.0, 5.0);
    let at = |a: f64| *f.trace.iter().find(|(t, ..)| *t >= a).unwrap();
    let (z0, z3, climb) = (at(0.0).1[2], at(3.0).1[2], -at(4.0).2[2]);
    eprintln!(
        "Stabilized: height {:.2} m at the switch, {:.2} m after 3 s centred; climb {climb:.2} m/s after 0.5 s of 0.2 throttle",
        -z0, -z3
    );
    assert!((z3 - z0).abs() <= 0.3, "centred: {z0} -> {z3}");
    assert!((0.6..=1.6).contains(&climb), "throttle up: {climb} m/s");
    assert!(
        f.texts.iter().all(|t| !t.contains("gains at bound")),
        "{:?}",
        f.texts
    );
}
