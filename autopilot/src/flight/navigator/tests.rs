//! The navigator against a commander with perfect tracking.

use super::*;
use crate::flight::commander::{Commander, CommanderConfig, MotorPolicy};

/// A vehicle that is exactly where its reference was last step (perfect tracking), so
/// these tests check the navigation logic alone.
struct Rig {
    nav: Navigator,
    cmd: Commander,
    state: VehicleState,
    t: f64,
    events: Vec<NavEvent>,
}

impl Rig {
    fn new() -> Self {
        Self {
            nav: Navigator::new(GuidanceConfig::default()),
            cmd: Commander::new(CommanderConfig::default()),
            state: VehicleState::default(),
            t: 0.0,
            events: Vec::new(),
        }
    }

    fn step(&mut self) {
        self.t += 0.005;
        let out = self.nav.update(self.t, &self.state, self.cmd.view());
        let _ = self.hand_over(out);
        let prev = self.state.pos_ned_m;
        if let MotorPolicy::Fly(r) = self.cmd.update(self.t, &self.state) {
            self.state.pos_ned_m = r.pos_ned_m;
        } else if self.cmd.phase() == Phase::Landed {
            self.state.pos_ned_m[2] = 0.0;
        }
        for (v, (p, q)) in self
            .state
            .vel_ned_m_s
            .iter_mut()
            .zip(self.state.pos_ned_m.iter().zip(prev))
        {
            *v = (p - q) / 0.005;
        }
        self.events.extend(self.nav.take_events());
    }

    fn run_until(&mut self, max_s: f64, mut done: impl FnMut(&Self) -> bool) {
        while self.t < max_s && !done(self) {
            self.step();
        }
    }

    fn command(&mut self, c: NavCommand) -> Result<(), Refusal> {
        let out = self.nav.command(c, self.cmd.view(), &self.state)?;
        self.hand_over(out)
    }

    /// What the flight stack does with the navigator's output.
    fn hand_over(&mut self, out: NavOutput) -> Result<(), Refusal> {
        if let Some(r) = out.track {
            let _ = self.cmd.track(r);
        }
        match out.request {
            Some(req) => {
                let result = self.cmd.command(req.command, &self.state, true);
                self.nav.outcome(req, result)
            }
            None => Ok(()),
        }
    }

    fn reached(&self) -> Vec<u16> {
        self.events
            .iter()
            .filter_map(|e| match e {
                NavEvent::ItemReached(s) => Some(*s),
                _ => None,
            })
            .collect()
    }
}

#[test]
fn mission_mode_without_a_mission_is_refused() {
    let mut r = Rig::new();
    assert_eq!(
        r.command(NavCommand::SetMode(Mode::Mission)),
        Err(Refusal::NoMission)
    );
    assert_eq!(r.nav.mission_state(), MissionState::NoMission);
}

#[test]
fn a_mission_takes_off_flies_its_waypoint_lands_and_reports_every_item() {
    let mut r = Rig::new();
    let items = vec![
        MissionItem {
            seq: 0,
            item: NavItem::Takeoff { altitude_m: 1.0 },
        },
        MissionItem {
            seq: 1,
            item: NavItem::Waypoint {
                pos_ned_m: [1.0, 0.5, -1.0],
                hold_s: 0.5,
                acceptance_m: Some(0.1),
            },
        },
        MissionItem {
            seq: 2,
            item: NavItem::Land { pos_ne_m: None },
        },
    ];
    let state = r.state;
    let out = r.nav.set_mission(items, r.cmd.view());
    assert_eq!(out, NavOutput::default());
    let _ = state;
    assert_eq!(r.nav.mission_state(), MissionState::NotStarted);
    r.command(NavCommand::Basic(Command::Arm)).unwrap();
    r.command(NavCommand::SetMode(Mode::Mission)).unwrap();
    r.run_until(60.0, |r| r.cmd.phase() == Phase::Disarmed);
    assert_eq!(r.reached(), vec![0, 1, 2]);
    assert_eq!(r.nav.mission_state(), MissionState::Complete);
    assert!(
        (r.state.pos_ned_m[0] - 1.0).abs() < 0.15 && (r.state.pos_ned_m[1] - 0.5).abs() < 0.15,
        "landed at {:?}",
        r.state.pos_ned_m
    );
    assert!(r.t < 40.0, "took {} s", r.t);
}

#[test]
fn return_climbs_to_the_return_altitude_flies_home_and_lands() {
    let mut r = Rig::new();
    r.command(NavCommand::Basic(Command::Arm)).unwrap();
    r.command(NavCommand::Basic(Command::Takeoff {
        altitude_m: Some(1.0),
    }))
    .unwrap();
    r.run_until(20.0, |r| r.cmd.phase() == Phase::Hold);
    r.command(NavCommand::Reposition {
        north_east_m: [2.0, -1.0],
        down_m: Some(-1.0),
    })
    .unwrap();
    r.run_until(40.0, |r| {
        (r.state.pos_ned_m[0] - 2.0).abs() < 0.05 && (r.state.pos_ned_m[1] + 1.0).abs() < 0.05
    });
    r.command(NavCommand::SetMode(Mode::Return)).unwrap();
    let mut highest = 0.0f64;
    let mut reached_home_high = false;
    while r.t < 120.0 && r.cmd.phase() != Phase::Disarmed {
        r.step();
        highest = highest.max(-r.state.pos_ned_m[2]);
        let [n, e, d] = r.state.pos_ned_m;
        reached_home_high |= n.hypot(e) < 0.25 && -d > 1.4;
    }
    let rtl = GuidanceConfig::default().rtl_return_alt_m;
    assert!((highest - rtl).abs() < 0.05, "climbed to {highest} m");
    assert!(reached_home_high, "did not come home at altitude");
    assert_eq!(r.cmd.phase(), Phase::Disarmed);
    assert!(r.state.pos_ned_m[0].hypot(r.state.pos_ned_m[1]) < 0.25);
}

#[test]
fn an_orbit_counts_its_turns_and_then_holds() {
    let mut r = Rig::new();
    r.command(NavCommand::Basic(Command::Arm)).unwrap();
    r.command(NavCommand::Basic(Command::Takeoff {
        altitude_m: Some(1.0),
    }))
    .unwrap();
    r.run_until(20.0, |r| r.cmd.phase() == Phase::Hold);
    r.command(NavCommand::Orbit(OrbitRequest {
        center_ne_m: Some([0.5, 0.0]),
        down_m: Some(-1.0),
        radius_m: 0.5,
        clockwise: true,
        speed_m_s: Some(0.5),
        turns: Some(2.0),
    }))
    .unwrap();
    assert_eq!(r.nav.mode(), Mode::Orbit);
    r.run_until(120.0, |r| r.nav.mode() == Mode::Hold);
    assert_eq!(r.nav.mode(), Mode::Hold, "orbit never ended");
    // Two turns of a 0.5 m circle at up to 0.5 m/s take at least 12.6 s.
    assert!(r.t > 12.0, "ended after {} s", r.t);
}
