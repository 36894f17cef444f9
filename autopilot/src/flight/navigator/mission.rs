//! The mission sequencer, in ArduPilot `AP_Mission`'s shape: [`Navigator::start_item`] sets
//! up the current item (a stage that guides, or a commander request), and
//! [`Navigator::verify_item`] decides, when that stage ends, whether the item is complete;
//! then the next item starts. After the last item the mission is complete and the vehicle
//! holds at the last point (or stays landed).
//!
//! ```text
//!   item k: start_item → (take-off | leg + wait | orbit | delay | turn | land | return)
//!           stage ends → verify_item → ITEM_REACHED(k) → start_item(k + 1)
//! ```
//!
//! Items with nothing to fly (DO_CHANGE_SPEED, DO_JUMP, DO_SET_ROI_*, DO_LAND_START, the
//! camera and payload items) complete as they start, and the next one starts in the same
//! step; at most [`MAX_IMMEDIATE_ITEMS`] of them in a row, so that a DO_JUMP loop with no
//! place to fly to cannot spin the step.

use super::{AfterLeg, Cx, MissionState, Mode, NavEvent, NavItem, Navigator, Purpose, Severity};
use super::{Stage, StageEnd, YawGoal};
use crate::flight::commander::{Command, Phase};
use crate::flight::control::wrap_pi;
use crate::flight::types::VehicleState;

/// Items that complete as they start, run one after another in one step at most.
const MAX_IMMEDIATE_ITEMS: usize = 64;

/// What starting one item did.
enum Started {
    /// The item is under way (a stage, or a request to the commander).
    Flying,
    /// The item completed at once and the next one is current: start it.
    Next,
    /// The item completed at once and it was the last: the mission is complete.
    Finished,
}

impl Navigator {
    /// True while mission items are being flown: in Mission mode, or in Return flying the
    /// mission's landing (RTL_TYPE's mission landing, from its DO_LAND_START).
    pub(super) fn flying_mission(&self) -> bool {
        self.state == MissionState::Active
            && (self.mode == Mode::Mission
                || (self.mode == Mode::Return && self.landing_by_mission))
    }

    /// Start the current mission item (`AP_Mission::start_command`), and the ones after it
    /// that complete at once.
    pub(super) fn start_item(&mut self, cx: &mut Cx, state: &VehicleState) {
        for _ in 0..MAX_IMMEDIATE_ITEMS {
            match self.start_one(cx, state) {
                Started::Flying | Started::Finished => return,
                Started::Next => {}
            }
        }
        self.text(
            Severity::Warning,
            "mission: jump loop with nothing to fly, holding",
        );
        let point = self.carrot.unwrap_or(cx.view.reference.pos_ned_m);
        self.stage = Stage::HoldAt { point };
    }

    fn start_one(&mut self, cx: &mut Cx, state: &VehicleState) -> Started {
        let Some(item) = self.mission.get(self.current).copied() else {
            self.finish_mission(cx);
            return Started::Finished;
        };
        let phase = cx.view.phase;
        // A mission started on the ground without a take-off first takes off; items with
        // nothing to fly run first.
        if matches!(phase, Phase::Idle | Phase::Landed)
            && !item.item.is_immediate()
            && !matches!(item.item, NavItem::Takeoff { .. } | NavItem::Delay { .. })
        {
            cx.request(
                Command::Takeoff { altitude_m: None },
                Purpose::MissionTakeoff,
            );
            return Started::Flying;
        }
        match item.item {
            NavItem::Takeoff { altitude_m } => {
                if matches!(phase, Phase::Idle | Phase::Landed) {
                    let above_ground = altitude_m - self.ground_above_home_m(state);
                    cx.request(
                        Command::Takeoff {
                            altitude_m: Some(above_ground.max(0.1)),
                        },
                        Purpose::TakeoffItem,
                    );
                } else if phase == Phase::Takeoff {
                    self.stage = Stage::TakeoffWait;
                } else {
                    let here = self.carrot.unwrap_or(cx.view.reference.pos_ned_m);
                    self.carrot = Some(here);
                    self.stage = Stage::Climb {
                        target: [here[0], here[1], self.home_ned_m[2] - altitude_m],
                        returning: false,
                    };
                }
            }
            NavItem::Waypoint {
                pos_ned_m,
                hold_s,
                acceptance_m,
                yaw_rad,
            } => {
                self.begin_guiding(cx, state);
                // A waypoint's yaw is flown on its leg (PX4 MIS_YAWMODE 0); an ROI wins.
                if let Some(heading) = yaw_rad
                    && !matches!(self.yaw_goal, Some(YawGoal::Roi(_)))
                {
                    self.yaw_goal = Some(YawGoal::heading(heading, &self.config));
                }
                let acc = acceptance_m.unwrap_or(self.config.acceptance_radius_m);
                self.begin_leg(state, pos_ned_m, acc, AfterLeg::Item { hold_s });
            }
            NavItem::LoiterTurns {
                center_ned_m,
                radius_m,
                clockwise,
                turns,
            } => {
                self.begin_guiding(cx, state);
                self.orbit.reset_turns();
                self.orbit_trim.reset();
                self.stage = Stage::Orbit {
                    center: center_ned_m,
                    radius_m,
                    clockwise,
                    turns: Some(turns),
                };
            }
            NavItem::Land { pos_ne_m } => match pos_ne_m {
                Some([x, y]) => {
                    self.begin_guiding(cx, state);
                    let z = self.carrot.unwrap_or(state.pos_ned_m)[2];
                    self.begin_leg(
                        state,
                        [x, y, z],
                        self.config.acceptance_radius_m,
                        AfterLeg::Land,
                    );
                }
                None => self.land_now(cx),
            },
            NavItem::ReturnToLaunch => {
                self.begin_guiding(cx, state);
                self.begin_return(cx);
            }
            NavItem::Delay { seconds } => {
                let point = self.carrot.unwrap_or(cx.view.reference.pos_ned_m);
                self.stage = Stage::Wait {
                    point,
                    until_s: self.now_s + seconds,
                };
            }
            NavItem::Yaw {
                heading_rad,
                rate_rad_s,
                direction,
                relative,
            } => {
                let now = cx.view.reference.yaw_rad;
                let heading = if relative {
                    let sign = if direction < 0 { -1.0 } else { 1.0 };
                    now + sign * heading_rad
                } else {
                    heading_rad
                };
                let heading = wrap_pi(heading);
                let rate = rate_rad_s.unwrap_or(self.config.auto_yaw_rate_rad_s);
                self.yaw_goal = Some(YawGoal::Heading {
                    rad: heading,
                    rate_rad_s: rate,
                    direction,
                });
                self.begin_guiding(cx, state);
                let point = self.carrot.unwrap_or(cx.view.reference.pos_ned_m);
                self.stage = Stage::Turn {
                    point,
                    heading_rad: heading,
                };
            }
            NavItem::Roi { point_ned_m } => {
                self.yaw_goal = point_ned_m.map(YawGoal::Roi);
                return self.advance(cx);
            }
            NavItem::ChangeSpeed { speed_m_s } => {
                if speed_m_s.is_some() && self.change_speed(speed_m_s).is_err() {
                    self.text(Severity::Warning, "speed out of range: unchanged");
                }
                return self.advance(cx);
            }
            NavItem::Jump { target_seq, repeat } => {
                let done = self.jumps_done.get(self.current).copied().unwrap_or(0);
                if done >= repeat {
                    return self.advance(cx);
                }
                if let Some(d) = self.jumps_done.get_mut(self.current) {
                    *d = done + 1;
                }
                let target = self
                    .mission
                    .iter()
                    .position(|i| i.seq >= target_seq)
                    .unwrap_or(self.mission.len());
                self.text(
                    Severity::Info,
                    format!("mission: jump to {target_seq}, {} of {repeat}", done + 1),
                );
                self.current = target;
                if self.current >= self.mission.len() {
                    self.finish_mission(cx);
                    return Started::Finished;
                }
                self.emit(NavEvent::CurrentChanged(self.current_seq()));
                return Started::Next;
            }
            NavItem::LandStart => return self.advance(cx),
            NavItem::NoDevice { device } => {
                self.text(
                    Severity::Info,
                    format!("item {}: no {device} on the Mambo, skipped", item.seq),
                );
                return self.advance(cx);
            }
        }
        Started::Flying
    }

    /// A stage ended: does it complete the current item (`AP_Mission::verify_command`)?
    /// Only while a mission is being flown.
    pub(super) fn verify_item(&mut self, end: StageEnd, cx: &mut Cx, state: &VehicleState) {
        if !self.flying_mission() {
            return;
        }
        let item = self.mission.get(self.current).map(|i| i.item);
        match end {
            // The take-off that a mission started on the ground flew before its first item
            // is not an item: start that item now.
            StageEnd::TakenOff if !matches!(item, Some(NavItem::Takeoff { .. })) => {
                self.start_item(cx, state);
            }
            StageEnd::Landed
                if !matches!(item, Some(NavItem::Land { .. } | NavItem::ReturnToLaunch)) => {}
            StageEnd::TakenOff | StageEnd::Arrived | StageEnd::Orbited | StageEnd::Landed => {
                self.item_reached(cx, state);
            }
        }
    }

    /// The current item is complete: report it and start the next (or finish).
    fn item_reached(&mut self, cx: &mut Cx, state: &VehicleState) {
        if !self.flying_mission() {
            return;
        }
        if let Started::Next = self.advance(cx) {
            self.start_item(cx, state);
        }
    }

    /// Report the current item reached and make the next one current; after the last, the
    /// mission is complete.
    fn advance(&mut self, cx: &mut Cx) -> Started {
        let seq = self.current_seq();
        self.emit(NavEvent::ItemReached(seq));
        self.current += 1;
        if self.current >= self.mission.len() {
            self.current = self.mission.len().saturating_sub(1);
            self.finish_mission(cx);
            Started::Finished
        } else {
            self.emit(NavEvent::CurrentChanged(self.current_seq()));
            Started::Next
        }
    }

    fn finish_mission(&mut self, cx: &Cx) {
        self.state = MissionState::Complete;
        self.yaw_goal = None;
        self.text(Severity::Info, "mission complete");
        let phase = cx.view.phase;
        if phase.is_flying() && phase != Phase::Landing {
            let point = self.carrot.unwrap_or(cx.view.reference.pos_ned_m);
            self.stage = Stage::HoldAt { point };
        }
    }

    /// Height of the ground under the vehicle above home, m (0 on flat ground at home).
    fn ground_above_home_m(&self, state: &VehicleState) -> f64 {
        self.home_ned_m[2] - state.pos_ned_m[2]
    }

    /// Make `seq` the current item; a mission being flown starts it at once.
    pub(super) fn set_current(
        &mut self,
        seq: u16,
        cx: &mut Cx,
        state: &VehicleState,
    ) -> Result<(), crate::flight::commander::Refusal> {
        let Some(index) = self.mission.iter().position(|i| i.seq == seq) else {
            return Err(crate::flight::commander::Refusal::BadParameter);
        };
        self.current = index;
        if self.state == MissionState::Complete {
            self.state = MissionState::NotStarted;
        }
        self.emit(NavEvent::CurrentChanged(seq));
        if self.flying_mission() && cx.view.phase.is_armed() {
            self.start_item(cx, state);
        }
        Ok(())
    }

    /// The index of the mission's first DO_LAND_START, if it has one.
    pub(super) fn land_start_index(&self) -> Option<usize> {
        self.mission
            .iter()
            .position(|i| matches!(i.item, NavItem::LandStart))
    }

    /// Where the mission's landing begins: the first place flown to after its
    /// DO_LAND_START, north/east, m.
    pub(super) fn land_start_ne_m(&self) -> Option<[f64; 2]> {
        let start = self.land_start_index()?;
        self.mission[start..].iter().find_map(|i| match i.item {
            NavItem::Waypoint { pos_ned_m, .. } => Some([pos_ned_m[0], pos_ned_m[1]]),
            NavItem::LoiterTurns { center_ned_m, .. } => Some([center_ned_m[0], center_ned_m[1]]),
            NavItem::Land { pos_ne_m } => pos_ne_m,
            _ => None,
        })
    }
}
