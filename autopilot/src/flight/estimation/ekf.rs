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
        // Over the slice, without short-circuit: the compiler vectorises it.
        self.x.is_finite()
            && self
                .p
                .as_slice()
                .iter()
                .fold(true, |ok, c| ok & c.is_finite())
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

        let f = Transition::new(&(-r * dt_s), &(-skew(&f_ned) * dt_s), dt_s);
        self.p = f.propagate(&self.p);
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
        self.fuse_tested(h, innovation, variance, gate_std).0
    }

    /// [`Self::fuse`], also giving the innovation test ratio innovation² / (gate²·S) (S the
    /// innovation variance; above 1 = rejected, as PX4's EKF2 test ratios) when there is a
    /// gate and the measurement was usable.
    pub fn fuse_tested(
        &mut self,
        h: &Row,
        innovation: f64,
        variance: f64,
        gate_std: Option<f64>,
    ) -> (Fusion, Option<f64>) {
        if !innovation.is_finite() || !variance.is_finite() || variance <= 0.0 {
            return (Fusion::Rejected, None);
        }
        let ph = sparse_product(&self.p, h);
        let s = h.dot(&ph) + variance;
        if !s.is_finite() || s <= 0.0 {
            return (Fusion::Rejected, None);
        }
        let ratio = gate_std
            .filter(|g| *g > 0.0)
            .map(|g| innovation * innovation / (g * g * s));
        if gate_std.is_some_and(|g| innovation * innovation > g * g * s) {
            return (Fusion::Rejected, ratio);
        }
        let k = ph / s;
        // P − k·phᵀ a column at a time (16-wide), then made symmetric in place.
        for (j, &phj) in ph.iter().enumerate() {
            let mut col = self.p.column_mut(j);
            col -= k * phj;
        }
        self.condition();
        self.inject(&(k * innovation));
        (Fusion::Accepted, ratio)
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

    /// Start estimating the accelerometer bias along body x and y at `bias_frd_m_s2` (std
    /// `std_m_s2`) from a filter that did not: until now the tilt absorbed that bias (the
    /// hover cannot tell them apart), so the attitude moves with it and keeps the specific
    /// force's NED direction, R̂(f − b̂), where it was. From δv' = −[R̂(f − b̂)]× δθ − R̂ δb
    /// with R̂(f − b̂) ≈ −g·ẑ: δθ_N = (R̂ δb)_E / g, δθ_E = −(R̂ δb)_N / g. The covariance
    /// carries the same coupling, so an error of the bias is one of the tilt as well.
    pub fn open_accel_bias_xy(
        &mut self,
        bias_frd_m_s2: [f64; 2],
        std_m_s2: f64,
        gravity_m_s2: f64,
    ) {
        let r = self.x.att.to_rotation_matrix().into_inner();
        // Tilt per unit bias along body x and y (columns).
        let tilt_per_bias = |axis: usize| {
            let u = r.column(axis);
            Vector3::new(u.y / gravity_m_s2, -u.x / gravity_m_s2, 0.0)
        };
        let m = [tilt_per_bias(0), tilt_per_bias(1)];
        let mut dx = Row::zeros();
        for axis in 0..2 {
            let step = bias_frd_m_s2[axis] - self.x.accel_bias_frd_m_s2[axis];
            dx[idx::ACCEL_BIAS + axis] = step;
            for j in 0..3 {
                dx[idx::ATT + j] += m[axis][j] * step;
            }
        }
        self.inject(&dx);
        let var = std_m_s2 * std_m_s2;
        for (axis, tilt) in m.iter().enumerate() {
            let b = idx::ACCEL_BIAS + axis;
            for j in 0..N {
                self.p[(b, j)] = 0.0;
                self.p[(j, b)] = 0.0;
            }
            self.p[(b, b)] = var;
            for (j, t) in tilt.iter().enumerate() {
                self.p[(idx::ATT + j, b)] = t * var;
                self.p[(b, idx::ATT + j)] = t * var;
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                self.p[(idx::ATT + i, idx::ATT + j)] +=
                    var * (m[0][i] * m[0][j] + m[1][i] * m[1][j]);
            }
        }
        self.condition();
    }

    /// Stop estimating the accelerometer bias along body x and y: the estimate stays as a
    /// fixed correction, uncorrelated with the rest.
    pub fn close_accel_bias_xy(&mut self) {
        for axis in 0..2 {
            let b = idx::ACCEL_BIAS + axis;
            for j in 0..N {
                self.p[(b, j)] = 0.0;
                self.p[(j, b)] = 0.0;
            }
        }
        self.clamp_diagonal();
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

    /// Keep P symmetric with a positive diagonal (in place: (p_ij + p_ji)/2 on each pair;
    /// the diagonal is unchanged by it).
    fn condition(&mut self) {
        for i in 0..N {
            for j in i + 1..N {
                let v = (self.p[(i, j)] + self.p[(j, i)]) * 0.5;
                self.p[(i, j)] = v;
                self.p[(j, i)] = v;
            }
        }
        self.clamp_diagonal();
    }

    fn clamp_diagonal(&mut self) {
        for i in 0..N {
            if self.p[(i, i)] < MIN_VARIANCE {
                self.p[(i, i)] = MIN_VARIANCE;
            }
        }
    }
}

/// P·h over the non-zero entries of h only, in ascending order (the terms a dense product
/// adds are zeros): a measurement row has one to six non-zeros of 16.
fn sparse_product(p: &Cov, h: &Row) -> Row {
    let mut out = Row::zeros();
    let mut first = true;
    for (k, &hk) in h.iter().enumerate() {
        if hk == 0.0 {
            continue;
        }
        for i in 0..N {
            let term = p[(i, k)] * hk;
            out[i] = if first { term } else { out[i] + term };
        }
        first = false;
    }
    out
}

/// Most non-zero entries in a row of the transition matrix F.
const MAX_ROW: usize = 7;

/// The error-state transition F = I + blocks (δθ ← δb_g, δv ← δθ and δb_a, δp ← δv), kept
/// as its rows' entries in ascending column order, so that F·P·Fᵀ costs about a tenth of
/// two dense 16×16 products. Within the blocks every entry is kept (zeros included) and the
/// sums run in the dense product's order, so the result is the dense one's.
struct Transition {
    /// (column, value) of each row's entries; `len[i]` of them are used.
    rows: [[(usize, f64); MAX_ROW]; N],
    len: [usize; N],
}

impl Transition {
    /// F from −R·dt (`neg_r_dt`), −[f]×·dt (`neg_skew_dt`) and dt.
    fn new(neg_r_dt: &Matrix3<f64>, neg_skew_dt: &Matrix3<f64>, dt_s: f64) -> Self {
        let mut rows = [[(0usize, 0.0f64); MAX_ROW]; N];
        let mut len = [0usize; N];
        let mut push = |i: usize, k: usize, v: f64| {
            if let (Some(row), Some(n)) = (rows.get_mut(i), len.get_mut(i)) {
                if let Some(slot) = row.get_mut(*n) {
                    *slot = (k, v);
                    *n += 1;
                }
            }
        };
        let dt_block = Matrix3::<f64>::identity() * dt_s;
        for i in 0..N {
            let r = i % 3;
            match i {
                _ if (idx::ATT..idx::ATT + 3).contains(&i) => {
                    push(i, i, 1.0);
                    for c in 0..3 {
                        push(i, idx::GYRO_BIAS + c, neg_r_dt[(r, c)]);
                    }
                }
                _ if (idx::VEL..idx::VEL + 3).contains(&i) => {
                    for c in 0..3 {
                        push(i, idx::ATT + c, neg_skew_dt[(r, c)]);
                    }
                    push(i, i, 1.0);
                    for c in 0..3 {
                        push(i, idx::ACCEL_BIAS + c, neg_r_dt[(r, c)]);
                    }
                }
                _ if (idx::POS..idx::POS + 3).contains(&i) => {
                    for c in 0..3 {
                        push(i, idx::VEL + c, dt_block[(r, c)]);
                    }
                    push(i, i, 1.0);
                }
                _ => push(i, i, 1.0),
            }
        }
        Self { rows, len }
    }

    /// M·Fᵀ: column i is Σ over row i's entries (k, v) of v·M[:, k], in order (16-wide
    /// column operations).
    fn times_ft(&self, m: &Cov) -> Cov {
        let mut out = Cov::zeros();
        for (i, (row, &n)) in self.rows.iter().zip(&self.len).enumerate() {
            let mut entries = row.iter().take(n);
            let Some(&(k0, v0)) = entries.next() else {
                continue;
            };
            let mut acc: Row = m.column(k0) * v0;
            for &(k, v) in entries {
                acc += m.column(k) * v;
            }
            out.set_column(i, &acc);
        }
        out
    }

    /// F·P·Fᵀ for a symmetric P: F·P = (P·Fᵀ)ᵀ, then (F·P)·Fᵀ.
    fn propagate(&self, p: &Cov) -> Cov {
        let fp = self.times_ft(p).transpose();
        self.times_ft(&fp)
    }
}

/// A unit row with 1 at `i`.
pub(super) fn unit_row(i: usize) -> Row {
    let mut h = Row::zeros();
    h[i] = 1.0;
    h
}
