//! The world around the airframe: the atmosphere, the wind, and disturbances that act on it.
//!
//! - [`atmosphere`]: the paper's Table 3 atmosphere, pressure with height.
//! - [`wind`]: none, constant, Dryden, 1−cos gust, and the paper's pulse perturbation.
//! - [`perturbation`]: the paper's §4.2 pulse + noise, at acceleration level.
//!
//! Each sub-model is pure and stepped with an explicit time; randomness comes from an
//! explicitly seeded RNG ([`crate::rng`]).

pub mod atmosphere;
pub mod perturbation;
pub mod wind;

/// External disturbance, entered at acceleration level as in the paper's Eq. 17
/// (`ẍ = f + g·u + d`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Disturbance {
    /// Linear acceleration added to the translational dynamics, NED frame, m/s².
    pub lin_acc_ned_m_s2: [f64; 3],
    /// Angular acceleration added to roll, pitch and yaw, rad/s² (Euler-rate axes for the
    /// paper plant, FRD body axes for the rigid body; the two agree near hover).
    pub ang_acc_rad_s2: [f64; 3],
}
