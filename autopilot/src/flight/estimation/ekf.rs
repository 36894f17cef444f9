//! The core of the estimator: a 16-state error-state (multiplicative) extended Kalman
//! filter, in the form of Solà, "Quaternion kinematics for the error-state Kalman filter"
//! (2017) §5–7 with the attitude error in the world frame, as PX4's EKF2 uses it.
//!
//! Nominal state: attitude q (FRD body → NED), velocity and position (NED), gyro bias and
//! accelerometer bias (FRD), and the barometer offset. Error state δx (16): δθ (NED small
//! rotation, R_true = (I + [δθ]×) R̂), δv, δp, δb_g, δb_a, δb_baro.
//!
//! Prediction with the IMU (specific force f, rate ω):
//! ```text
//!   a = R̂ (f − b̂_a) + g·ẑ        p ← p + v dt + ½ a dt²    v ← v + a dt
//!   q ← q ⊗ exp((ω − b̂_g) dt)
//!   δθ' = −R̂ δb_g     δv' = −[R̂(f − b̂_a)]× δθ − R̂ δb_a     δp' = δv     biases: random walks
//! ```
//! Measurements are fused one scalar at a time ([`Ekf::fuse`]) and the error is injected
//! into the nominal state after each, so the next one is linearised about the corrected
//! state. Pure math: no sensor knowledge here.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

/// Size of the error state.
pub(super) const N: usize = 16;
/// The error-state covariance.
pub(super) type Cov = SMatrix<f64, N, N>;
/// A measurement row (H of one scalar measurement) or an error-state vector.
pub(super) type Row = SVector<f64, N>;

/// Offsets of the error-state blocks.
pub(super) mod idx {
    /// δθ, NED small rotation (3).
    pub const ATT: usize = 0;
    /// δv, NED (3).
    pub const VEL: usize = 3;
    /// δp, NED (3).
    pub const POS: usize = 6;
    /// δb_g, FRD (3).
    pub const GYRO_BIAS: usize = 9;
    /// δb_a, FRD (3).
    pub const ACCEL_BIAS: usize = 12;
    /// δb_baro (1).
    pub const BARO_OFFSET: usize = 15;
}

/// The nominal (full) state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Nominal {
    /// Attitude, FRD body → NED.
    pub att: UnitQuaternion<f64>,
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: Vector3<f64>,
    /// Position, NED, m.
    pub pos_ned_m: Vector3<f64>,
    /// Gyro bias, FRD, rad/s.
    pub gyro_bias_frd_rad_s: Vector3<f64>,
    /// Accelerometer bias, FRD, m/s².
    pub accel_bias_frd_m_s2: Vector3<f64>,
    /// Barometer offset: pressure altitude − reference − height, m.
    pub baro_offset_m: f64,
}

impl Nominal {
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.att.coords.iter().all(|c| c.is_finite())
            && self.vel_ned_m_s.iter().all(|c| c.is_finite())
            && self.pos_ned_m.iter().all(|c| c.is_finite())
            && self.gyro_bias_frd_rad_s.iter().all(|c| c.is_finite())
            && self.accel_bias_frd_m_s2.iter().all(|c| c.is_finite())
            && self.baro_offset_m.is_finite()
    }
}

/// Process-noise intensities (variance per second of each error state's driving noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ProcessNoise {
    /// Gyro white noise, (rad/s)²/Hz.
    pub gyro: f64,
    /// Accelerometer white noise, (m/s²)²/Hz.
    pub accel: f64,
    /// Gyro-bias walk, (rad/s²)²/Hz.
    pub gyro_bias: f64,
    /// Accelerometer-bias walk per body axis, (m/s³)²/Hz (0 for an axis not estimated).
    pub accel_bias: [f64; 3],
    /// Baro-offset walk, m²/s.
    pub baro_offset: f64,
}

/// The outcome of one scalar fusion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Fusion {
    /// Fused.
    Accepted,
    /// Outside the innovation gate (or degenerate); the state is unchanged.
    Rejected,
}

/// The filter: nominal state and error covariance.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Ekf {
    /// Nominal state.
    pub x: Nominal,
    /// Error-state covariance.
    pub p: Cov,
}

/// The skew-symmetric matrix of `v` ([v]× w = v × w).
pub(super) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Smallest variance kept on the diagonal.
const MIN_VARIANCE: f64 = 1e-14;

impl Ekf {
    /// A filter at `x` with a diagonal covariance of the standard deviations `std`.
    pub fn new(x: Nominal, std: &Row) -> Self {
        let p = Cov::from_diagonal(&std.component_mul(std));
        Self { x, p }
    }

    /// Standard deviation of error state `i`.
    pub fn std(&self, i: usize) -> f64 {
        self.p[(i, i)].max(0.0).sqrt()
    }

    /// True when the state and covariance are finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.p.iter().all(|c| c.is_finite())
    }

    /// Propagate over `dt_s` with the specific force `accel_frd_m_s2` and rate
    /// `gyro_frd_rad_s` (both raw: the biases are removed here).
    pub fn predict(
        &mut self,
        gyro_frd_rad_s: &Vector3<f64>,
        accel_frd_m_s2: &Vector3<f64>,
        dt_s: f64,
        gravity_m_s2: f64,
        q: &ProcessNoise,
    ) {
        let r = self.x.att.to_rotation_matrix().into_inner();
        let omega = gyro_frd_rad_s - self.x.gyro_bias_frd_rad_s;
        let f_ned = r * (accel_frd_m_s2 - self.x.accel_bias_frd_m_s2);
        let acc = f_ned + Vector3::new(0.0, 0.0, gravity_m_s2);
        self.x.pos_ned_m += self.x.vel_ned_m_s * dt_s + acc * (0.5 * dt_s * dt_s);
        self.x.vel_ned_m_s += acc * dt_s;
        let att = self.x.att * UnitQuaternion::from_scaled_axis(omega * dt_s);
        self.x.att = UnitQuaternion::new_normalize(att.into_inner());

        let mut f = Cov::identity();
        f.fixed_view_mut::<3, 3>(idx::ATT, idx::GYRO_BIAS)
            .copy_from(&(-r * dt_s));
        f.fixed_view_mut::<3, 3>(idx::VEL, idx::ATT)
            .copy_from(&(-skew(&f_ned) * dt_s));
        f.fixed_view_mut::<3, 3>(idx::VEL, idx::ACCEL_BIAS)
            .copy_from(&(-r * dt_s));
        f.fixed_view_mut::<3, 3>(idx::POS, idx::VEL)
            .copy_from(&(Matrix3::identity() * dt_s));
        self.p = f * self.p * f.transpose();
        for i in 0..3 {
            self.p[(idx::ATT + i, idx::ATT + i)] += q.gyro * dt_s;
            self.p[(idx::VEL + i, idx::VEL + i)] += q.accel * dt_s;
            // Position: the ½·a·dt² part of the accelerometer noise.
            self.p[(idx::POS + i, idx::POS + i)] += q.accel * dt_s * dt_s * dt_s / 3.0;
            self.p[(idx::GYRO_BIAS + i, idx::GYRO_BIAS + i)] += q.gyro_bias * dt_s;
            self.p[(idx::ACCEL_BIAS + i, idx::ACCEL_BIAS + i)] += q.accel_bias[i] * dt_s;
        }
        self.p[(idx::BARO_OFFSET, idx::BARO_OFFSET)] += q.baro_offset * dt_s;
        self.condition();
    }

    /// Fuse the scalar measurement with row `h`, innovation `innovation` (measured −
    /// predicted) and noise variance `variance`. With a `gate_std`, an innovation beyond
    /// that many standard deviations is rejected.
    pub fn fuse(
        &mut self,
        h: &Row,
        innovation: f64,
        variance: f64,
        gate_std: Option<f64>,
    ) -> Fusion {
        if !innovation.is_finite() || !variance.is_finite() || variance <= 0.0 {
            return Fusion::Rejected;
        }
        let ph = self.p * h;
        let s = h.dot(&ph) + variance;
        if !s.is_finite() || s <= 0.0 {
            return Fusion::Rejected;
        }
        if let Some(g) = gate_std {
            if innovation * innovation > g * g * s {
                return Fusion::Rejected;
            }
        }
        let k = ph / s;
        self.p -= k * ph.transpose();
        self.condition();
        self.inject(&(k * innovation));
        Fusion::Accepted
    }

    /// Add `extra` (≥ 0) to the variance of error state `i` (used to re-open a gate).
    pub fn inflate(&mut self, i: usize, extra: f64) {
        if extra.is_finite() && extra > 0.0 {
            self.p[(i, i)] += extra;
        }
    }

    /// Set position or velocity component `i` (an index in [`idx::VEL`]..[`idx::POS`] + 3)
    /// to `value` with variance `variance`, uncorrelated with the rest: a reset, not a
    /// measurement, so no other state (a bias) learns from the jump.
    pub fn reset(&mut self, i: usize, value: f64, variance: f64) {
        match i {
            i if (idx::VEL..idx::VEL + 3).contains(&i) => self.x.vel_ned_m_s[i - idx::VEL] = value,
            i if (idx::POS..idx::POS + 3).contains(&i) => self.x.pos_ned_m[i - idx::POS] = value,
            _ => return,
        }
        for j in 0..N {
            self.p[(i, j)] = 0.0;
            self.p[(j, i)] = 0.0;
        }
        self.p[(i, i)] = variance.max(MIN_VARIANCE);
    }

    /// Move the nominal state by the error estimate `dx`.
    fn inject(&mut self, dx: &Row) {
        let dth = Vector3::new(dx[idx::ATT], dx[idx::ATT + 1], dx[idx::ATT + 2]);
        let att = UnitQuaternion::from_scaled_axis(dth) * self.x.att;
        self.x.att = UnitQuaternion::new_normalize(att.into_inner());
        self.x.vel_ned_m_s += dx.fixed_rows::<3>(idx::VEL);
        self.x.pos_ned_m += dx.fixed_rows::<3>(idx::POS);
        self.x.gyro_bias_frd_rad_s += dx.fixed_rows::<3>(idx::GYRO_BIAS);
        self.x.accel_bias_frd_m_s2 += dx.fixed_rows::<3>(idx::ACCEL_BIAS);
        self.x.baro_offset_m += dx[idx::BARO_OFFSET];
    }

    /// Keep P symmetric with a positive diagonal.
    fn condition(&mut self) {
        let pt = self.p.transpose();
        self.p = (self.p + pt) * 0.5;
        for i in 0..N {
            if self.p[(i, i)] < MIN_VARIANCE {
                self.p[(i, i)] = MIN_VARIANCE;
            }
        }
    }
}

/// A unit row with 1 at `i`.
pub(super) fn unit_row(i: usize) -> Row {
    let mut h = Row::zeros();
    h[i] = 1.0;
    h
}
