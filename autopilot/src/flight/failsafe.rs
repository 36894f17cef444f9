//! The failsafes: pure checks stepped with the flight stack on simulated time, so that they
//! fire at the same simulated moment at any `--speed` and in process. Names and semantics
//! follow PX4 (`spec/reliability.md` §2): data-link loss (COM_DL_LOSS_T, NAV_DLL_ACT), low
//! battery (BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR, COM_LOW_BAT_ACT), the geofence
//! (GF_MAX_HOR_DIST, GF_MAX_VER_DIST, GF_ACTION); plus IMU loss (motors off), an invalid
//! estimate, and the APID's adaptation reaching its bounds.
//!
//! The monitor only decides. It returns what fired (the action and the operator's text);
//! the stack carries the action out. The most severe action of a flight wins: a later,
//! milder failsafe is reported but does not undo a Land with a Hold.

mod config;

pub use config::{
    BatteryAction, EstimatorAction, FailsafeConfig, FenceAction, LinkLossAction, ManualLossAction,
    OffboardLossAction,
};

use super::navigator::Severity;

/// What a failsafe does, mildest first (the order is the severity).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Action {
    /// Report only.
    Warn,
    /// Hold position.
    Hold,
    /// Return to launch.
    Return,
    /// Land where it is.
    Land,
    /// Motors off at once.
    Terminate,
}

/// The failsafes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Ground-station heartbeats stopped.
    GcsLoss,
    /// Battery below the low level.
    BatteryLow,
    /// Battery below the critical level.
    BatteryCritical,
    /// Battery below the emergency level.
    BatteryEmergency,
    /// Outside the geofence.
    Geofence,
    /// No usable IMU sample.
    ImuLoss,
    /// The state estimate is invalid.
    Estimator,
    /// An APID channel's adaptation reached its bounds and was stopped.
    Adaptation,
    /// The sensor stream (the simulator) stopped: nothing more can be flown.
    SensorStreamLoss,
    /// The Offboard setpoints stopped while in Offboard.
    OffboardLoss,
    /// Manual control stopped while in a manual mode.
    ManualLoss,
}

impl Kind {
    const ALL: [Kind; 11] = [
        Kind::GcsLoss,
        Kind::BatteryLow,
        Kind::BatteryCritical,
        Kind::BatteryEmergency,
        Kind::Geofence,
        Kind::ImuLoss,
        Kind::Estimator,
        Kind::Adaptation,
        Kind::SensorStreamLoss,
        Kind::OffboardLoss,
        Kind::ManualLoss,
    ];

    fn bit(self) -> u16 {
        1 << (self as u16)
    }
}

/// The set of failsafes whose condition holds now.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Active(u16);

impl Active {
    /// True when `kind` is active.
    pub fn contains(self, kind: Kind) -> bool {
        self.0 & kind.bit() != 0
    }

    /// True when none is.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The active failsafes.
    pub fn iter(self) -> impl Iterator<Item = Kind> {
        Kind::ALL.into_iter().filter(move |k| self.contains(*k))
    }

    fn set(&mut self, kind: Kind, on: bool) {
        if on {
            self.0 |= kind.bit();
        } else {
            self.0 &= !kind.bit();
        }
    }
}

/// A failsafe that fired (or cleared) this step.
#[derive(Debug, Clone, PartialEq)]
pub struct Trigger {
    /// Which.
    pub kind: Kind,
    /// What to do (None when it cleared or only reports).
    pub action: Option<Action>,
    /// STATUSTEXT severity.
    pub severity: Severity,
    /// STATUSTEXT text (at most 50 characters).
    pub text: String,
}

/// What the monitor looks at each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Simulated time, s.
    pub now_s: f64,
    /// The motors are armed.
    pub armed: bool,
    /// In the air and flown by the controllers (not landing, not on the ground).
    pub airborne: bool,
    /// The step's IMU sample was usable.
    pub imu_ok: bool,
    /// The estimate is valid (attitude, altitude, horizontal).
    pub estimate_valid: bool,
    /// Battery charge left, 0..1.
    pub battery_remaining: f64,
    /// Horizontal distance from home, m.
    pub home_distance_m: f64,
    /// Height above home, m.
    pub home_height_m: f64,
    /// Where the position breaks the fence plan's zones; None when inside them (or there
    /// are none).
    pub zone_breach: Option<crate::flight::geofence::Breach>,
    /// Simulated time of the last ground-station heartbeat, s (None: none seen yet).
    pub gcs_heartbeat_s: Option<f64>,
    /// An APID channel stopped adapting this step (its name).
    pub adaptation_stopped: Option<&'static str>,
    /// In Offboard: how long since the last valid setpoint, s (infinite if none came);
    /// None outside Offboard.
    pub offboard_silence_s: Option<f64>,
    /// In a manual mode and armed: how long no manual control came, s (None otherwise).
    pub manual_silence_s: Option<f64>,
}

/// The failsafe monitor.
#[derive(Debug, Clone)]
pub struct Monitor {
    config: FailsafeConfig,
    active: Active,
    imu_ok_s: Option<f64>,
    estimate_bad_since_s: Option<f64>,
    /// The most severe action taken this flight (reset when the vehicle arms again).
    taken: Option<Action>,
    was_armed: bool,
}

impl Monitor {
    /// A monitor with nothing active.
    pub fn new(config: FailsafeConfig) -> Self {
        Self {
            config,
            active: Active::default(),
            imu_ok_s: None,
            estimate_bad_since_s: None,
            taken: None,
            was_armed: false,
        }
    }

    /// New settings, at once.
    pub fn set_config(&mut self, config: FailsafeConfig) {
        self.config = config;
    }

    /// The failsafes whose condition holds.
    pub fn active(&self) -> Active {
        self.active
    }

    /// The sensor stream stopped (the process's link reports it; no step follows).
    pub fn sensor_stream_lost(&mut self) {
        self.active.set(Kind::SensorStreamLoss, true);
    }

    /// The most severe action taken since the vehicle last armed.
    pub fn taken(&self) -> Option<Action> {
        self.taken
    }

    /// One step: what fired or cleared. Actions that would not be more severe than one
    /// already taken this flight come back as reports only.
    pub fn update(&mut self, o: &Observation) -> Vec<Trigger> {
        let c = self.config;
        let mut out = Vec::new();
        if o.armed && !self.was_armed {
            self.taken = None;
        }
        self.was_armed = o.armed;
        // IMU loss: motors off, always (nothing may be flown on a stale estimate).
        if o.imu_ok {
            self.imu_ok_s = Some(o.now_s);
        }
        let imu_age = self.imu_ok_s.map_or(f64::INFINITY, |t| o.now_s - t);
        let imu_lost = o.armed && imu_age >= c.imu_timeout_s;
        self.edge(
            &mut out,
            Kind::ImuLoss,
            imu_lost || (self.active.contains(Kind::ImuLoss) && !o.imu_ok),
            || {
                (
                    Some(Action::Terminate),
                    Severity::Emergency,
                    format!("IMU lost for {imu_age:.2} s: motors off"),
                )
            },
            "IMU data back",
        );

        // Estimator: invalid for `estimator_timeout_s` while airborne.
        if o.estimate_valid || !o.airborne {
            self.estimate_bad_since_s = None;
        } else if self.estimate_bad_since_s.is_none() {
            self.estimate_bad_since_s = Some(o.now_s);
        }
        let bad_for = self.estimate_bad_since_s.map_or(0.0, |t| o.now_s - t);
        // Fires in flight; once fired it holds until the estimate is valid again.
        let est_failed = if self.active.contains(Kind::Estimator) {
            !o.estimate_valid
        } else {
            self.estimate_bad_since_s.is_some() && bad_for >= c.estimator_timeout_s
        };
        let est_action = match c.estimator_action {
            EstimatorAction::Warn => Action::Warn,
            EstimatorAction::Land => Action::Land,
            EstimatorAction::Terminate => Action::Terminate,
        };
        self.edge(
            &mut out,
            Kind::Estimator,
            est_failed,
            || {
                (
                    Some(est_action),
                    Severity::Critical,
                    format!("estimate invalid for {bad_for:.1} s: {est_action:?}"),
                )
            },
            "estimate valid again",
        );

        // Ground-station link loss: only after one was seen, as PX4.
        if c.gcs_loss_action != LinkLossAction::Disabled {
            // In flight only, as PX4: a vehicle that takes off after the link went quiet
            // still gets the action when it is airborne.
            let silent = o
                .gcs_heartbeat_s
                .is_some_and(|t| o.now_s - t >= c.gcs_loss_timeout_s);
            // Once fired it holds (after the landing too) until a heartbeat comes.
            let lost = silent && (o.airborne || self.active.contains(Kind::GcsLoss));
            let action = match c.gcs_loss_action {
                LinkLossAction::Hold => Action::Hold,
                LinkLossAction::Return => Action::Return,
                LinkLossAction::Land | LinkLossAction::Disabled => Action::Land,
            };
            self.edge(
                &mut out,
                Kind::GcsLoss,
                lost,
                || {
                    (
                        Some(action),
                        Severity::Critical,
                        format!("ground station lost: {action:?}"),
                    )
                },
                "ground station regained",
            );
        } else {
            self.active.set(Kind::GcsLoss, false);
        }

        // Offboard setpoints lost (PX4 COM_OF_LOSS_T, COM_OBL_RC_ACT): once per loss; it
        // ends when the vehicle leaves Offboard (the action makes it) or a setpoint comes.
        let offboard_action = match c.offboard_loss_action {
            OffboardLossAction::Return => Action::Return,
            OffboardLossAction::Land => Action::Land,
            OffboardLossAction::Terminate | OffboardLossAction::Disarm => Action::Terminate,
            _ => Action::Hold,
        };
        self.stream_loss(
            Kind::OffboardLoss,
            o.offboard_silence_s,
            c.offboard_loss_timeout_s,
            offboard_action,
            "offboard setpoints",
            &mut out,
        );
        // Manual control lost in a manual mode (PX4 COM_RC_LOSS_T, NAV_RCL_ACT), the same way.
        let manual_action = match c.manual_loss_action {
            ManualLossAction::Disabled => Action::Warn,
            ManualLossAction::Hold => Action::Hold,
            ManualLossAction::Return => Action::Return,
            ManualLossAction::Land => Action::Land,
            ManualLossAction::Terminate | ManualLossAction::Disarm => Action::Terminate,
        };
        self.stream_loss(
            Kind::ManualLoss,
            o.manual_silence_s,
            c.manual_loss_timeout_s,
            manual_action,
            "manual control",
            &mut out,
        );

        // Battery: low warns, critical acts, emergency lands (never cleared: no recharge).
        let r = o.battery_remaining;
        let pct = r * 100.0;
        self.latch(
            &mut out,
            Kind::BatteryLow,
            o.armed && r < c.battery_low,
            || {
                (
                    None,
                    Severity::Warning,
                    format!("battery low: {pct:.0}% left"),
                )
            },
        );
        let critical_action = match c.battery_action {
            BatteryAction::Warn => None,
            BatteryAction::Land => Some(Action::Land),
            BatteryAction::ReturnThenLand => Some(Action::Return),
        };
        self.latch(
            &mut out,
            Kind::BatteryCritical,
            o.armed && r < c.battery_critical,
            || {
                let what = critical_action.map_or("warning only".to_string(), |a| format!("{a:?}"));
                (
                    critical_action,
                    Severity::Critical,
                    format!("battery critical: {pct:.0}% left, {what}"),
                )
            },
        );
        let emergency_action = (c.battery_action != BatteryAction::Warn).then_some(Action::Land);
        self.latch(
            &mut out,
            Kind::BatteryEmergency,
            o.armed && r < c.battery_emergency,
            || {
                let what = emergency_action.map_or("warning only", |_| "Land");
                (
                    emergency_action,
                    Severity::Emergency,
                    format!("battery emergency: {pct:.0}% left, {what}"),
                )
            },
        );

        // Geofence: distance from home and height above it, in flight.
        let over_h = c.fence_max_horizontal_m > 0.0 && o.home_distance_m > c.fence_max_horizontal_m;
        let over_v = c.fence_max_vertical_m > 0.0 && o.home_height_m > c.fence_max_vertical_m;
        let over_zone = o.zone_breach.is_some();
        if c.fence_action != FenceAction::None {
            let action = match c.fence_action {
                FenceAction::None | FenceAction::Warn => Action::Warn,
                FenceAction::Hold => Action::Hold,
                FenceAction::Return => Action::Return,
                FenceAction::Terminate => Action::Terminate,
                FenceAction::Land => Action::Land,
            };
            let (d, h) = (o.home_distance_m, o.home_height_m);
            // Fires in flight; once fired it holds until the vehicle is back inside.
            let breached = (over_h || over_v || over_zone)
                && (o.airborne || self.active.contains(Kind::Geofence));
            self.edge(
                &mut out,
                Kind::Geofence,
                breached,
                || {
                    let what = if over_h {
                        format!("{d:.1} m from home")
                    } else if over_v {
                        format!("{h:.1} m high")
                    } else {
                        o.zone_breach.map(|b| b.to_string()).unwrap_or_default()
                    };
                    (
                        Some(action),
                        Severity::Critical,
                        format!("geofence breached, {what}: {action:?}"),
                    )
                },
                "back inside the geofence",
            );
        } else {
            self.active.set(Kind::Geofence, false);
        }

        // Adaptation: reported once per channel (the controller already contained it).
        if let Some(channel) = o.adaptation_stopped {
            self.active.set(Kind::Adaptation, true);
            out.push(Trigger {
                kind: Kind::Adaptation,
                action: None,
                severity: Severity::Warning,
                text: format!("APID {channel}: gains at bound, fixed PID"),
            });
        } else if !o.armed {
            self.active.set(Kind::Adaptation, false);
        }

        // Only escalate.
        for t in &mut out {
            if let Some(a) = t.action {
                if a == Action::Warn || self.taken.is_some_and(|taken| taken >= a) {
                    t.action = None;
                } else {
                    self.taken = Some(a);
                }
            }
        }
        out
    }

    /// A failsafe that fires when `on` becomes true and clears (with `cleared` as text) when
    /// it becomes false again.
    fn edge(
        &mut self,
        out: &mut Vec<Trigger>,
        kind: Kind,
        on: bool,
        fire: impl FnOnce() -> (Option<Action>, Severity, String),
        cleared: &str,
    ) {
        let was = self.active.contains(kind);
        if on && !was {
            let (action, severity, text) = fire();
            out.push(Trigger {
                kind,
                action,
                severity,
                text,
            });
        } else if !on && was {
            out.push(Trigger {
                kind,
                action: None,
                severity: Severity::Info,
                text: cleared.to_string(),
            });
        }
        self.active.set(kind, on);
    }

    /// A failsafe that, once fired, stays active until disarm.
    /// A client's stream (`what`) silent for `silence_s` (None: not watched) beyond
    /// `timeout_s`: `action` once per loss, active until the stream comes back or is no
    /// longer watched.
    fn stream_loss(
        &mut self,
        kind: Kind,
        silence_s: Option<f64>,
        timeout_s: f64,
        action: Action,
        what: &str,
        out: &mut Vec<Trigger>,
    ) {
        match silence_s {
            Some(age) if age > timeout_s => {
                if !self.active.contains(kind) {
                    let age = if age.is_finite() { age } else { 0.0 };
                    out.push(Trigger {
                        kind,
                        action: Some(action),
                        severity: Severity::Critical,
                        text: format!("{what} lost for {age:.1} s: {action:?}"),
                    });
                }
                self.active.set(kind, true);
            }
            _ => self.active.set(kind, false),
        }
    }

    fn latch(
        &mut self,
        out: &mut Vec<Trigger>,
        kind: Kind,
        on: bool,
        fire: impl FnOnce() -> (Option<Action>, Severity, String),
    ) {
        if on && !self.active.contains(kind) {
            let (action, severity, text) = fire();
            out.push(Trigger {
                kind,
                action,
                severity,
                text,
            });
            self.active.set(kind, true);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn flying(now_s: f64) -> Observation {
        Observation {
            now_s,
            armed: true,
            airborne: true,
            imu_ok: true,
            estimate_valid: true,
            battery_remaining: 0.9,
            home_distance_m: 0.0,
            home_height_m: 1.0,
            zone_breach: None,
            gcs_heartbeat_s: Some(now_s),
            adaptation_stopped: None,
            offboard_silence_s: None,
            manual_silence_s: None,
        }
    }

    #[test]
    fn offboard_setpoints_lost_beyond_com_of_loss_t_fire_the_action_once() {
        let mut m = Monitor::new(FailsafeConfig {
            offboard_loss_action: OffboardLossAction::Land,
            ..FailsafeConfig::default()
        });
        let at = |age: Option<f64>| Observation {
            offboard_silence_s: age,
            manual_silence_s: None,
            ..flying(10.0)
        };
        assert!(m.update(&at(Some(0.9))).is_empty());
        assert!(
            m.update(&at(Some(1.0))).is_empty(),
            "PX4: more than COM_OF_LOSS_T"
        );
        let fired = m.update(&at(Some(1.05)));
        assert_eq!(fired.len(), 1);
        assert_eq!(fired[0].kind, Kind::OffboardLoss);
        assert_eq!(fired[0].action, Some(Action::Land));
        assert_eq!(fired[0].text, "offboard setpoints lost for 1.1 s: Land");
        assert!(m.update(&at(Some(2.0))).is_empty(), "once per loss");
        // Out of Offboard (the action flew) it ends without a message; PX4's Position (0)
        // is flown as Hold.
        assert!(m.update(&at(None)).is_empty());
        assert!(!m.active().contains(Kind::OffboardLoss));
        let mut m = Monitor::new(FailsafeConfig::default());
        let fired = m.update(&at(Some(f64::INFINITY)));
        assert_eq!(fired[0].action, Some(Action::Hold));
        assert_eq!(
            OffboardLossAction::from_px4_code(7),
            Some(OffboardLossAction::Disarm)
        );
        assert_eq!(OffboardLossAction::from_px4_code(8), None);
        assert_eq!(OffboardLossAction::Return.px4_code(), 3);
    }

    #[test]
    fn nothing_fires_in_a_healthy_flight() {
        let mut m = Monitor::new(FailsafeConfig {
            gcs_loss_action: LinkLossAction::Land,
            fence_max_horizontal_m: 5.0,
            ..FailsafeConfig::default()
        });
        for i in 0..2000 {
            assert!(m.update(&flying(i as f64 * 0.005)).is_empty());
        }
        assert!(m.active().is_empty());
    }

    #[test]
    fn a_ground_station_silent_for_the_timeout_triggers_the_action_once_and_clears_on_return() {
        let mut m = Monitor::new(FailsafeConfig {
            gcs_loss_action: LinkLossAction::Return,
            gcs_loss_timeout_s: 5.0,
            ..FailsafeConfig::default()
        });
        let mut fired = Vec::new();
        for i in 0..2000 {
            let t = i as f64 * 0.005;
            let o = Observation {
                gcs_heartbeat_s: Some(0.0),
                ..flying(t)
            };
            for tr in m.update(&o) {
                fired.push((t, tr));
            }
        }
        assert_eq!(fired.len(), 1, "{fired:?}");
        let (t, tr) = &fired[0];
        assert!((*t - 5.0).abs() < 0.006, "fired at {t}");
        assert_eq!(tr.action, Some(Action::Return));
        assert!(m.active().contains(Kind::GcsLoss));
        // Landed, still silent: it holds (no "regained").
        let landed = Observation {
            airborne: false,
            gcs_heartbeat_s: Some(0.0),
            ..flying(9.0)
        };
        assert!(m.update(&landed).is_empty());
        assert!(m.active().contains(Kind::GcsLoss));
        let back = m.update(&flying(10.0));
        assert_eq!(back[0].text, "ground station regained");
        assert!(!m.active().contains(Kind::GcsLoss));
    }

    #[test]
    fn a_milder_action_does_not_replace_a_more_severe_one() {
        let mut m = Monitor::new(FailsafeConfig {
            battery_action: BatteryAction::Land,
            fence_max_horizontal_m: 1.0,
            fence_action: FenceAction::Hold,
            ..FailsafeConfig::default()
        });
        let low = Observation {
            battery_remaining: 0.06,
            ..flying(1.0)
        };
        let t = m.update(&low);
        assert!(t.iter().any(|t| t.action == Some(Action::Land)), "{t:?}");
        let out = Observation {
            home_distance_m: 2.0,
            ..low
        };
        let t = m.update(&out);
        assert_eq!(t.len(), 1);
        assert_eq!(t[0].kind, Kind::Geofence);
        assert_eq!(t[0].action, None, "Hold must not replace Land");
    }

    #[test]
    fn disabled_failsafes_never_fire() {
        let mut m = Monitor::new(FailsafeConfig {
            gcs_loss_action: LinkLossAction::Disabled,
            fence_max_horizontal_m: 1.0,
            fence_action: FenceAction::None,
            battery_action: BatteryAction::Warn,
            estimator_action: EstimatorAction::Warn,
            ..FailsafeConfig::default()
        });
        for i in 0..4000 {
            let t = i as f64 * 0.005;
            let o = Observation {
                gcs_heartbeat_s: Some(0.0),
                home_distance_m: 3.0,
                battery_remaining: 0.01,
                estimate_valid: false,
                ..flying(t)
            };
            for tr in m.update(&o) {
                assert_eq!(tr.action, None, "{tr:?}");
            }
        }
    }
}
