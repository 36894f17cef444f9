//! The mission sequencer, in ArduPilot `AP_Mission`'s shape: [`Navigator::start_item`] sets
//! up the current item (a stage that guides, or a commander request), and
//! [`Navigator::verify_item`] decides, when that stage ends, whether the item is complete;
//! then the next item starts. After the last item the mission is complete and the vehicle
//! holds at the last point (or stays landed).
//!
//! ```text
//!   item k: start_item → (take-off | leg + wait | orbit | delay | land | return | speed)
//!           stage ends → verify_item → ITEM_REACHED(k) → start_item(k + 1)
//! ```

use super::{AfterLeg, Cx, MissionState, Mode, NavEvent, NavItem, Navigator, Purpose, Severity};
use super::{Stage, StageEnd};
use crate::flight::commander::{Command, Phase};
use crate::flight::types::VehicleState;

impl Navigator {
    /// Start the current mission item (`AP_Mission::start_command`).
    pub(super) fn start_item(&mut self, cx: &mut Cx, state: &VehicleState) {
        let Some(item) = self.mission.get(self.current).copied() else {
            self.finish_mission(cx);
            return;
        };
        let phase = cx.view.phase;
        // A mission started on the ground without a take-off first takes off.
        if matches!(phase, Phase::Idle | Phase::Landed)
            && !matches!(
                item.item,
                NavItem::Takeoff { .. } | NavItem::ChangeSpeed { .. } | NavItem::Delay { .. }
            )
        {
            cx.request(
                Command::Takeoff { altitude_m: None },
                Purpose::MissionTakeoff,
            );
            return;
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
            } => {
                self.begin_guiding(cx, state);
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
            NavItem::ChangeSpeed { speed_m_s } => {
                if speed_m_s.is_some() && self.change_speed(speed_m_s).is_err() {
                    self.text(Severity::Warning, "speed out of range: unchanged");
                }
                self.item_reached(cx, state);
            }
        }
    }

    /// A stage ended: does it complete the current item (`AP_Mission::verify_command`)?
    /// Only while a mission is being flown.
    pub(super) fn verify_item(&mut self, end: StageEnd, cx: &mut Cx, state: &VehicleState) {
        if self.mode != Mode::Mission || self.state != MissionState::Active {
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
        if self.mode != Mode::Mission || self.state != MissionState::Active {
            return;
        }
        let seq = self.current_seq();
        self.emit(NavEvent::ItemReached(seq));
        self.current += 1;
        if self.current >= self.mission.len() {
            self.current = self.mission.len().saturating_sub(1);
            self.finish_mission(cx);
        } else {
            self.emit(NavEvent::CurrentChanged(self.current_seq()));
            self.start_item(cx, state);
        }
    }

    fn finish_mission(&mut self, cx: &Cx) {
        self.state = MissionState::Complete;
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
        if self.mode == Mode::Mission
            && self.state == MissionState::Active
            && cx.view.phase.is_armed()
        {
            self.start_item(cx, state);
        }
        Ok(())
    }
}
