//! Failsafe settings (`[failsafe]` of the autopilot config): PX4's parameters and actions.

use config_loader::{ConfigError, Validator};
use serde::{Deserialize, Serialize};

/// What the vehicle does when the ground station is lost (PX4 NAV_DLL_ACT).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LinkLossAction {
    /// Nothing (PX4's default).
    #[default]
    Disabled,
    /// Hold position.
    Hold,
    /// Return to launch.
    Return,
    /// Land where it is.
    Land,
}

impl LinkLossAction {
    /// PX4's NAV_DLL_ACT number (0 disabled, 1 hold, 2 return, 3 land).
    pub fn px4_code(self) -> i32 {
        match self {
            Self::Disabled => 0,
            Self::Hold => 1,
            Self::Return => 2,
            Self::Land => 3,
        }
    }

    /// From PX4's NAV_DLL_ACT number.
    pub fn from_px4_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::Disabled),
            1 => Some(Self::Hold),
            2 => Some(Self::Return),
            3 => Some(Self::Land),
            _ => None,
        }
    }
}

/// What the vehicle does when the Offboard setpoints stop (PX4 COM_OBL_RC_ACT). Without
/// sticks, PX4's Position, Altitude, Manual and Hold all keep the vehicle where it is: they
/// are flown as Hold (the number is kept for the parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OffboardLossAction {
    /// Position mode (0, PX4's default).
    #[default]
    Position,
    /// Altitude mode (1).
    Altitude,
    /// Manual / Stabilized (2).
    Manual,
    /// Return to launch (3).
    Return,
    /// Land (4).
    Land,
    /// Hold (5).
    Hold,
    /// Flight termination (6).
    Terminate,
    /// Disarm (7).
    Disarm,
}

impl OffboardLossAction {
    const ALL: [Self; 8] = [
        Self::Position,
        Self::Altitude,
        Self::Manual,
        Self::Return,
        Self::Land,
        Self::Hold,
        Self::Terminate,
        Self::Disarm,
    ];

    /// PX4's COM_OBL_RC_ACT number.
    pub fn px4_code(self) -> i32 {
        self as i32
    }

    /// From PX4's COM_OBL_RC_ACT number.
    pub fn from_px4_code(code: i32) -> Option<Self> {
        usize::try_from(code)
            .ok()
            .and_then(|i| Self::ALL.get(i).copied())
    }
}

/// What the vehicle does when manual control stops in a manual mode (PX4 NAV_RCL_ACT).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ManualLossAction {
    /// Nothing (0).
    Disabled,
    /// Hold position (1).
    Hold,
    /// Return to launch (2, PX4's default).
    #[default]
    Return,
    /// Land (3).
    Land,
    /// Flight termination (5).
    Terminate,
    /// Lockdown: disarm (6).
    Disarm,
}

impl ManualLossAction {
    /// PX4's NAV_RCL_ACT number.
    pub fn px4_code(self) -> i32 {
        match self {
            Self::Disabled => 0,
            Self::Hold => 1,
            Self::Return => 2,
            Self::Land => 3,
            Self::Terminate => 5,
            Self::Disarm => 6,
        }
    }

    /// From PX4's NAV_RCL_ACT number (4, the old "terminate", is not offered).
    pub fn from_px4_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::Disabled),
            1 => Some(Self::Hold),
            2 => Some(Self::Return),
            3 => Some(Self::Land),
            5 => Some(Self::Terminate),
            6 => Some(Self::Disarm),
            _ => None,
        }
    }
}

/// What the vehicle does on low battery (PX4 COM_LOW_BAT_ACT).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BatteryAction {
    /// Warn only (PX4's default, 0).
    #[default]
    Warn,
    /// Land at the critical level (2).
    Land,
    /// Return at the critical level, land at the emergency level (3).
    ReturnThenLand,
}

impl BatteryAction {
    /// PX4's COM_LOW_BAT_ACT number.
    pub fn px4_code(self) -> i32 {
        match self {
            Self::Warn => 0,
            Self::Land => 2,
            Self::ReturnThenLand => 3,
        }
    }

    /// From PX4's COM_LOW_BAT_ACT number (older PX4's 1, "return", is taken as 3).
    pub fn from_px4_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::Warn),
            2 => Some(Self::Land),
            1 | 3 => Some(Self::ReturnThenLand),
            _ => None,
        }
    }
}

/// What the vehicle does on a geofence breach (PX4 GF_ACTION).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FenceAction {
    /// Nothing (0).
    None,
    /// Warn only (1).
    Warn,
    /// Hold where it is (2, PX4's default).
    #[default]
    Hold,
    /// Return to launch (3).
    Return,
    /// Motors off (4).
    Terminate,
    /// Land where it is (5).
    Land,
}

impl FenceAction {
    /// PX4's GF_ACTION number.
    pub fn px4_code(self) -> i32 {
        match self {
            Self::None => 0,
            Self::Warn => 1,
            Self::Hold => 2,
            Self::Return => 3,
            Self::Terminate => 4,
            Self::Land => 5,
        }
    }

    /// From PX4's GF_ACTION number.
    pub fn from_px4_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::None),
            1 => Some(Self::Warn),
            2 => Some(Self::Hold),
            3 => Some(Self::Return),
            4 => Some(Self::Terminate),
            5 => Some(Self::Land),
            _ => None,
        }
    }
}

/// What the vehicle does when its state estimate becomes invalid in flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorAction {
    /// Warn only (0).
    Warn,
    /// Land where it is (1, the default: PX4 lands when it loses its position in an auto mode).
    #[default]
    Land,
    /// Motors off (2).
    Terminate,
}

impl EstimatorAction {
    /// The COM_EKF_ACT number.
    pub fn code(self) -> i32 {
        match self {
            Self::Warn => 0,
            Self::Land => 1,
            Self::Terminate => 2,
        }
    }

    /// From the COM_EKF_ACT number.
    pub fn from_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::Warn),
            1 => Some(Self::Land),
            2 => Some(Self::Terminate),
            _ => None,
        }
    }
}

/// Failsafe settings (`[failsafe]`). Every timeout counts simulated seconds, so the
/// failsafes behave the same at any `--speed` (at 20× a 10 s link-loss timeout passes in
/// half a second of wall time: scale it, as PX4's docs advise for COM_DL_LOSS_T).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FailsafeConfig {
    /// Ground-station heartbeats (MAV_TYPE_GCS) missing this long count as a lost link, s
    /// (PX4 COM_DL_LOSS_T, 10 s, range 5–300).
    pub gcs_loss_timeout_s: f64,
    /// What to do then (PX4 NAV_DLL_ACT; off by default, as in PX4).
    pub gcs_loss_action: LinkLossAction,
    /// Usable battery capacity, mA·h (PX4 BAT1_CAPACITY; the Mambo's pack is 660 mA·h).
    pub battery_capacity_mah: f64,
    /// Charge fraction of the low-battery warning (PX4 BAT_LOW_THR).
    pub battery_low: f64,
    /// Charge fraction of the critical level, where the action starts (PX4 BAT_CRIT_THR).
    pub battery_critical: f64,
    /// Charge fraction of the emergency level, where the vehicle lands (PX4 BAT_EMERGEN_THR).
    pub battery_emergency: f64,
    /// What to do at the critical level (PX4 COM_LOW_BAT_ACT).
    pub battery_action: BatteryAction,
    /// Largest horizontal distance from home, m (PX4 GF_MAX_HOR_DIST; 0 = no limit).
    pub fence_max_horizontal_m: f64,
    /// Largest height above home, m (PX4 GF_MAX_VER_DIST; 0 = no limit).
    pub fence_max_vertical_m: f64,
    /// What to do on a breach (PX4 GF_ACTION).
    pub fence_action: FenceAction,
    /// No usable IMU sample for this long in flight stops the motors, s. Not optional: with
    /// no IMU the estimate is stale and nothing may be flown on it.
    pub imu_timeout_s: f64,
    /// An invalid estimate (attitude, altitude or horizontal) for this long in flight
    /// triggers `estimator_action`, s.
    pub estimator_timeout_s: f64,
    /// What to do then.
    pub estimator_action: EstimatorAction,
    /// Allow MAV_CMD_INJECT_FAILURE (PX4 SYS_FAILURE_EN; off by default).
    pub failure_injection: bool,
    /// Offboard setpoints missing this long in Offboard count as lost, s (PX4
    /// COM_OF_LOSS_T, 1 s, range 0–60).
    pub offboard_loss_timeout_s: f64,
    /// What to do then (PX4 COM_OBL_RC_ACT).
    pub offboard_loss_action: OffboardLossAction,
    /// Manual control missing this long in a manual mode counts as lost, s (PX4
    /// COM_RC_LOSS_T, 0.5 s, range 0–35).
    pub manual_loss_timeout_s: f64,
    /// What to do then (PX4 NAV_RCL_ACT).
    pub manual_loss_action: ManualLossAction,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            gcs_loss_timeout_s: 10.0,
            gcs_loss_action: LinkLossAction::Disabled,
            battery_capacity_mah: 660.0,
            battery_low: 0.15,
            battery_critical: 0.07,
            battery_emergency: 0.05,
            battery_action: BatteryAction::Warn,
            fence_max_horizontal_m: 0.0,
            fence_max_vertical_m: 0.0,
            fence_action: FenceAction::Hold,
            imu_timeout_s: 0.2,
            estimator_timeout_s: 1.0,
            estimator_action: EstimatorAction::Land,
            failure_injection: false,
            offboard_loss_timeout_s: 1.0,
            offboard_loss_action: OffboardLossAction::Position,
            manual_loss_timeout_s: 0.5,
            manual_loss_action: ManualLossAction::Return,
        }
    }
}

impl FailsafeConfig {
    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &std::path::Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.within(
            "failsafe.gcs_loss_timeout_s",
            self.gcs_loss_timeout_s,
            5.0,
            300.0,
        )?;
        v.within(
            "failsafe.offboard_loss_timeout_s",
            self.offboard_loss_timeout_s,
            0.0,
            60.0,
        )?;
        v.within(
            "failsafe.manual_loss_timeout_s",
            self.manual_loss_timeout_s,
            0.0,
            35.0,
        )?;
        v.within(
            "failsafe.battery_capacity_mah",
            self.battery_capacity_mah,
            1.0,
            100_000.0,
        )?;
        v.within("failsafe.battery_low", self.battery_low, 0.0, 1.0)?;
        v.within("failsafe.battery_critical", self.battery_critical, 0.0, 1.0)?;
        v.within(
            "failsafe.battery_emergency",
            self.battery_emergency,
            0.0,
            1.0,
        )?;
        v.within(
            "failsafe.fence_max_horizontal_m",
            self.fence_max_horizontal_m,
            0.0,
            10_000.0,
        )?;
        v.within(
            "failsafe.fence_max_vertical_m",
            self.fence_max_vertical_m,
            0.0,
            10_000.0,
        )?;
        v.within("failsafe.imu_timeout_s", self.imu_timeout_s, 0.01, 1.0)?;
        v.within(
            "failsafe.estimator_timeout_s",
            self.estimator_timeout_s,
            0.1,
            10.0,
        )
    }
}
