//! Time series recorded by the harness, one sample per control step.

/// One control step of a closed-loop run. NED world frame; attitude is ZYX Euler (roll,
/// pitch, yaw) of the FRD body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceSample {
    /// Simulated time at the start of the step, s.
    pub t_s: f64,
    /// Measured position, NED, m.
    pub pos_ned_m: [f64; 3],
    /// Position reference, NED, m.
    pub pos_ref_ned_m: [f64; 3],
    /// Measured roll, pitch, yaw, rad.
    pub att_rad: [f64; 3],
    /// Attitude reference (φd, θd from Eq. 12; ψd), rad.
    pub att_ref_rad: [f64; 3],
    /// Control inputs U1 (N), U2 (N), U3 (N), U4 (N·m) applied during the step.
    pub u: [f64; 4],
}

/// A whole run of one controller.
#[derive(Debug, Clone, PartialEq)]
pub struct RunTrace {
    /// Controller name as printed: "apid", "sta" or "tanh".
    pub controller: String,
    /// Whether the §4.2 perturbation was on.
    pub perturbed: bool,
    /// One sample per control step, in time order.
    pub samples: Vec<TraceSample>,
}
