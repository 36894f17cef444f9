//! The typed values that flow through the flight stack. NED world frame, FRD body,
//! ZYX Euler angles; SI units and radians.

/// What the controllers see of the vehicle (truth in the in-process harness, the
/// estimate in SITL).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// Position, NED, m.
    pub pos_ned_m: [f64; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub euler_rad: [f64; 3],
    /// Time derivatives of roll, pitch, yaw, rad/s.
    pub euler_rate_rad_s: [f64; 3],
}

/// A position and yaw reference with its derivatives (NED).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionReference {
    /// Position, NED, m.
    pub pos_ned_m: [f64; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// Acceleration, NED, m/s².
    pub acc_ned_m_s2: [f64; 3],
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
    /// Yaw acceleration, rad/s².
    pub yaw_acc_rad_s2: f64,
    /// Roll and pitch given directly (Offboard attitude setpoints, the manual attitude
    /// modes) instead of by the position loop; None = the position loop (Eq. 12) flies.
    pub attitude: Option<AttitudeCommand>,
}

/// Roll and pitch references for the attitude laws, with the collective thrust or the
/// altitude channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeCommand {
    /// Roll reference φd, rad.
    pub roll_rad: f64,
    /// Pitch reference θd, rad.
    pub pitch_rad: f64,
    /// Collective thrust U1, N; None = the altitude channel tracks the reference's z.
    pub thrust_n: Option<f64>,
}

/// What the controller commands each step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutput {
    /// U1 (collective thrust, N), U2 (roll, N), U3 (pitch, N), U4 (yaw torque, N·m).
    pub u: [f64; 4],
    /// The attitude reference of this step: φd, θd from Eq. 12 (before filtering) and ψd, rad.
    pub att_ref_rad: [f64; 3],
    /// True when U1 was clipped by the thrust limits.
    pub u1_limited: bool,
}

/// ZYX Euler angles [roll, pitch, yaw] (rad) as the body-to-NED quaternion [w, x, y, z].
pub fn quaternion(euler_rad: [f64; 3]) -> [f64; 4] {
    let [r, p, y] = euler_rad.map(|v| v * 0.5);
    let (sr, cr) = r.sin_cos();
    let (sp, cp) = p.sin_cos();
    let (sy, cy) = y.sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}
