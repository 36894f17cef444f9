//! The world around the airframe: disturbances that act on it.
//!
//! Each sub-model is pure and stepped with an explicit time; randomness comes from an
//! explicitly seeded RNG ([`crate::rng`]).

pub mod perturbation;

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
