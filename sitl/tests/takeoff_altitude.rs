//! PX4's take-off altitude rule in the flight stack: MIS_TAKEOFF_ALT is the minimum take-off,
//! a request below it (below home too) is raised to it and said so, none given means it, and
//! a request above the altitude limit is refused with a message naming the limit.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use autopilot::flight::commander::{Command, Phase, Refusal};
use autopilot::flight::navigator::{NavEvent, Severity};
use autopilot::flight::stack::FlightStack;

/// Arm at 1 s, ask for a take-off to `altitude_m` (m above the take-off point), fly 20 s.
/// Returns the take-off's result, the highest truth altitude and the messages.
fn take_off(altitude_m: Option<f64>) -> (Result<(), Refusal>, f64, Vec<(Severity, String)>) {
    let (world, stack) = common::sitl_config();
    let mut result = None;
    let mut texts = Vec::new();
    let take = |st: &mut FlightStack, texts: &mut Vec<(Severity, String)>| {
        for e in st.take_events() {
            if let NavEvent::Text(s, t) = e {
                texts.push((s, t));
            }
        }
    };
    let rec = sitl::inprocess::fly_with(world, stack, 20 * 200, |t_s, st, status| {
        if status.is_some() {
            take(st, &mut texts);
            return true;
        }
        if result.is_none() && t_s >= 1.0 && st.estimate().is_valid() {
            st.command(Command::Arm).expect("arm");
            result = Some(st.command(Command::Takeoff { altitude_m }));
        }
        true
    })
    .expect("flight");
    let highest = rec.iter().map(|r| -r.pos_ned_m[2]).fold(0.0, f64::max);
    if let Some(last) = rec.last() {
        if result == Some(Ok(())) {
            assert_eq!(last.status.phase, Phase::Hold, "holds after the take-off");
        }
    }
    (result.expect("the take-off was asked"), highest, texts)
}

fn said(texts: &[(Severity, String)], severity: Severity, text: &str) -> bool {
    texts.iter().any(|(s, t)| *s == severity && t == text)
}

#[test]
fn a_take_off_below_home_climbs_to_mis_takeoff_alt_and_says_so() {
    // 1.0 m AMSL with home at 488 m: 487 m below the take-off point.
    let (result, highest, texts) = take_off(Some(-487.0));
    assert_eq!(result, Ok(()));
    assert!((highest - 1.0).abs() < 0.1, "climbed to {highest} m");
    assert!(
        said(
            &texts,
            Severity::Critical,
            "Using minimum takeoff altitude: 1.00 m"
        ),
        "{texts:?}"
    );
}

#[test]
fn a_take_off_without_an_altitude_climbs_to_mis_takeoff_alt_and_says_so_as_info() {
    let (result, highest, texts) = take_off(None);
    assert_eq!(result, Ok(()));
    assert!((highest - 1.0).abs() < 0.1, "climbed to {highest} m");
    assert!(
        said(
            &texts,
            Severity::Info,
            "Using minimum takeoff altitude: 1.00 m"
        ),
        "{texts:?}"
    );
}

#[test]
fn a_take_off_above_the_altitude_limit_is_refused_with_a_message_naming_it() {
    let (result, highest, texts) = take_off(Some(25.0));
    assert_eq!(result, Err(Refusal::BadParameter));
    assert!(highest < 0.05, "left the ground: {highest} m");
    assert!(
        said(
            &texts,
            Severity::Warning,
            "Takeoff refused: 25.0 m above the 10.0 m limit"
        ),
        "{texts:?}"
    );
}
