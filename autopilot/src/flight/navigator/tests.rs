//! The navigator against a commander with perfect tracking.

use super::*;
use crate::flight::commander::{Commander, CommanderConfig, MotorPolicy};
use std::f64::consts::FRAC_PI_2;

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
            self.state.euler_rad[2] = r.yaw_rad;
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
                yaw_rad: None,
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
    r.take_off();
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
    r.take_off();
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

fn mi(seq: u16, item: NavItem) -> MissionItem {
    MissionItem { seq, item }
}

fn waypoint(n: f64, e: f64) -> NavItem {
    NavItem::Waypoint {
        pos_ned_m: [n, e, -1.0],
        hold_s: 0.0,
        acceptance_m: Some(0.1),
        yaw_rad: None,
    }
}

impl Rig {
    /// Arm, take off to 1 m and wait for Hold.
    fn take_off(&mut self) {
        self.command(NavCommand::Basic(Command::Arm)).unwrap();
        let up = Command::Takeoff {
            altitude_m: Some(1.0),
        };
        self.command(NavCommand::Basic(up)).unwrap();
        self.run_until(20.0, |r| r.cmd.phase() == Phase::Hold);
    }

    /// Arm and fly `items` as a mission until disarmed (or `max_s`).
    fn fly_mission(&mut self, items: Vec<MissionItem>, max_s: f64) {
        let _ = self.nav.set_mission(items, self.cmd.view());
        self.command(NavCommand::Basic(Command::Arm)).unwrap();
        self.command(NavCommand::SetMode(Mode::Mission)).unwrap();
        self.run_until(max_s, |r| r.cmd.phase() == Phase::Disarmed);
    }

    fn texts(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| match e {
                NavEvent::Text(_, t) => Some(t.clone()),
                _ => None,
            })
            .collect()
    }
}

#[test]
fn a_do_jump_repeats_its_loop_its_count_and_then_goes_on() {
    let mut r = Rig::new();
    r.fly_mission(
        vec![
            mi(0, NavItem::Takeoff { altitude_m: 1.0 }),
            mi(1, waypoint(0.5, 0.0)),
            mi(2, waypoint(0.5, 0.5)),
            mi(
                3,
                NavItem::Jump {
                    target_seq: 1,
                    repeat: 2,
                },
            ),
            mi(4, NavItem::Land { pos_ne_m: None }),
        ],
        200.0,
    );
    let reached = r.reached();
    assert_eq!(
        reached.iter().filter(|&&s| s == 2).count(),
        3,
        "{reached:?}"
    );
    assert_eq!(reached.last(), Some(&4));
    let jumps: Vec<String> = r
        .texts()
        .into_iter()
        .filter(|t| t.contains("jump"))
        .collect();
    assert_eq!(
        jumps,
        ["mission: jump to 1, 1 of 2", "mission: jump to 1, 2 of 2"]
    );
    assert_eq!(r.nav.mission_state(), MissionState::Complete);
}

#[test]
fn a_jump_loop_with_nothing_to_fly_holds_instead_of_spinning() {
    let mut r = Rig::new();
    r.take_off();
    let _ = r.nav.set_mission(
        vec![
            mi(0, NavItem::ChangeSpeed { speed_m_s: None }),
            mi(
                1,
                NavItem::Jump {
                    target_seq: 0,
                    repeat: 1000,
                },
            ),
        ],
        r.cmd.view(),
    );
    r.command(NavCommand::SetMode(Mode::Mission)).unwrap();
    r.step();
    assert!(
        r.texts()
            .iter()
            .any(|t| t == "mission: jump loop with nothing to fly, holding")
    );
}

#[test]
fn condition_yaw_turns_at_its_rate_and_direction_then_the_mission_goes_on() {
    let mut r = Rig::new();
    let _ = r.nav.set_mission(
        vec![
            mi(0, NavItem::Takeoff { altitude_m: 1.0 }),
            // 90° counter-clockwise from north: −90°, at 30°/s.
            mi(
                1,
                NavItem::Yaw {
                    heading_rad: FRAC_PI_2,
                    rate_rad_s: Some(30f64.to_radians()),
                    direction: -1,
                    relative: true,
                },
            ),
            mi(2, waypoint(0.5, 0.0)),
            mi(3, NavItem::Land { pos_ne_m: None }),
        ],
        r.cmd.view(),
    );
    r.command(NavCommand::Basic(Command::Arm)).unwrap();
    r.command(NavCommand::SetMode(Mode::Mission)).unwrap();
    r.run_until(30.0, |r| r.reached().contains(&0));
    let t0 = r.t;
    r.run_until(60.0, |r| r.reached().contains(&1));
    let turn_s = r.t - t0;
    assert!(
        (r.state.euler_rad[2] + FRAC_PI_2).abs() < 0.06,
        "yaw {}",
        r.state.euler_rad[2]
    );
    assert!(
        (2.9..3.5).contains(&turn_s),
        "turned 90° in {turn_s} s at 30°/s"
    );
    r.run_until(120.0, |r| r.cmd.phase() == Phase::Disarmed);
    assert_eq!(r.reached(), vec![0, 1, 2, 3]);
    // The heading stays where the turn left it.
    assert!((r.state.euler_rad[2] + FRAC_PI_2).abs() < 0.06);
}

#[test]
fn an_roi_is_faced_on_every_leg_until_roi_none() {
    let mut r = Rig::new();
    let roi = [3.0, 3.0, -1.0];
    let _ = r.nav.set_mission(
        vec![
            mi(0, NavItem::Takeoff { altitude_m: 1.0 }),
            mi(
                1,
                NavItem::Roi {
                    point_ned_m: Some(roi),
                },
            ),
            mi(2, waypoint(1.0, 0.0)),
            mi(3, waypoint(0.0, 1.0)),
            mi(4, NavItem::Roi { point_ned_m: None }),
            mi(5, waypoint(0.0, 0.0)),
        ],
        r.cmd.view(),
    );
    r.command(NavCommand::Basic(Command::Arm)).unwrap();
    r.command(NavCommand::SetMode(Mode::Mission)).unwrap();
    let facing = |r: &Rig| {
        let p = r.state.pos_ned_m;
        (roi[1] - p[1]).atan2(roi[0] - p[0])
    };
    for seq in [2, 3] {
        r.run_until(120.0, |r| r.reached().contains(&seq));
        let off = wrap_pi(r.state.euler_rad[2] - facing(&r));
        assert!(off.abs() < 0.05, "item {seq}: {off} rad off the ROI");
    }
    let kept = r.state.euler_rad[2];
    r.run_until(120.0, |r| r.reached().contains(&5));
    assert!(
        (r.state.euler_rad[2] - kept).abs() < 1e-9,
        "ROI none keeps the heading"
    );
}

#[test]
fn a_payload_item_says_the_mambo_has_no_such_device_and_goes_on() {
    let mut r = Rig::new();
    r.fly_mission(
        vec![
            mi(0, NavItem::Takeoff { altitude_m: 1.0 }),
            mi(1, NavItem::NoDevice { device: "camera" }),
            mi(2, NavItem::Land { pos_ne_m: None }),
        ],
        60.0,
    );
    assert_eq!(r.reached(), vec![0, 1, 2]);
    assert!(
        r.texts()
            .contains(&"item 1: no camera on the Mambo, skipped".to_string())
    );
}

/// Up 1 m, fly to (4, 0), then Return with `rtl_type`; where it lands.
fn return_from_away(
    rtl_type: u8,
    rally: Vec<[f64; 2]>,
    mission: Vec<MissionItem>,
) -> (Rig, [f64; 3]) {
    let mut r = Rig::new();
    r.nav.set_config(GuidanceConfig {
        rtl_type,
        ..GuidanceConfig::default()
    });
    r.nav.set_rally_points(rally);
    let _ = r.nav.set_mission(mission, r.cmd.view());
    r.take_off();
    r.command(NavCommand::Reposition {
        north_east_m: [4.0, 0.0],
        down_m: Some(-1.0),
    })
    .unwrap();
    r.run_until(60.0, |r| (r.state.pos_ned_m[0] - 4.0).abs() < 0.02);
    r.command(NavCommand::SetMode(Mode::Return)).unwrap();
    r.run_until(200.0, |r| r.cmd.phase() == Phase::Disarmed);
    assert_eq!(r.cmd.phase(), Phase::Disarmed, "never landed");
    let p = r.state.pos_ned_m;
    (r, p)
}

#[test]
fn return_lands_at_the_closest_rally_point_with_rtl_type_1_or_3_and_home_with_0() {
    let rally = vec![[5.0, 2.0], [-3.0, 0.0]];
    for rtl_type in [1, 3] {
        let (r, p) = return_from_away(rtl_type, rally.clone(), Vec::new());
        assert!(
            (p[0] - 5.0).hypot(p[1] - 2.0) < 0.25,
            "RTL_TYPE {rtl_type} landed at {p:?}"
        );
        assert!(
            r.texts()
                .contains(&"return: to the closest rally point".to_string())
        );
    }
    let (_, p) = return_from_away(0, rally, Vec::new());
    assert!(p[0].hypot(p[1]) < 0.25, "RTL_TYPE 0 landed at {p:?}");
}

#[test]
fn return_with_rtl_type_2_flies_the_mission_landing_after_do_land_start() {
    let mission = vec![
        mi(0, NavItem::Takeoff { altitude_m: 1.0 }),
        mi(1, waypoint(1.0, 1.0)),
        mi(2, NavItem::LandStart),
        mi(3, waypoint(3.0, 3.0)),
        mi(
            4,
            NavItem::Land {
                pos_ne_m: Some([3.0, 4.0]),
            },
        ),
    ];
    let (r, p) = return_from_away(2, Vec::new(), mission);
    assert!((p[0] - 3.0).hypot(p[1] - 4.0) < 0.25, "landed at {p:?}");
    let reached = r.reached();
    assert!(reached.ends_with(&[3, 4]), "{reached:?}");
    assert!(
        !reached.contains(&1),
        "the mission before DO_LAND_START is not flown: {reached:?}"
    );
    assert_eq!(r.nav.mode(), Mode::Return);
}
