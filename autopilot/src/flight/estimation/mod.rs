//! State estimation from the sensors only: what the controllers fly on in SITL instead of
//! the truth.
//!
//! # What this implements
//! A 16-state error-state EKF ([`ekf`]): attitude, velocity, position, gyro bias,
//! accelerometer bias and barometer offset, propagated with the IMU at every step. It keeps
//! the structure of the Parrot Minidrone model's estimator (`spec/simulator.md` §4: an
//! attitude filter fed by the gyro, the accelerometer as gravity reference and the
//! magnetometer; Kalman filters for altitude on sonar + pressure and for velocity/position
//! on optical flow) but runs it as one filter, so that the couplings the separate filters
//! miss are kept: in flight a quadrotor's accelerometer measures thrust, not gravity, so the
//! tilt (and the gyro bias) is observed through the optical-flow velocity, as in PX4's EKF2.
//! By default the accelerometer bias is estimated along body z only: along x and y it
//! cannot be told from a tilt in hover, and the tilt absorbs it.
//! The design, equations, defaults and measured errors are in `docs/estimation.md`.
//!
//! # Measurements
//! | source | model | when |
//! | --- | --- | --- |
//! | accelerometer | direction of f = gravity | landed; in flight only without velocity aiding |
//! | magnetometer | heading of R̂·m (tilt-compensated), declination from the config; yaw only | every sample |
//! | barometer | pressure altitude − reference = height + offset | every sample |
//! | sonar | −d·cφcθ = z (flat ground at z = 0) | strictly inside its range (a limit is a clipped reading), tilt < limit |
//! | optical flow | body velocity d·(flow − gyro + b̂_g·Δt)/Δt against the window's mean estimate | quality > 0, height and tilt valid |
//! | GNSS | position and velocity against the estimate `gps_delay_s` ago | only with `use_gps` |
//! | landed | v = 0, position held, z = 0, ω = b_g (gyro-bias calibration) | while `landed`, after a settle time following a touchdown |
//! | ground | z ≤ 0: height and sinking speed reset to the floor | in flight |
//!
//! Every measurement passes an innovation gate; a sensor rejected ten times in a row has its
//! state's variance re-opened. Non-finite inputs are dropped (a bad IMU sample is replaced by
//! the last good one) and a step that would leave a non-finite state is undone: no NaN comes
//! out and nothing panics.

mod baro_scale;
pub mod config;
mod ekf;
mod history;

#[cfg(test)]
mod synthetic;
#[cfg(test)]
mod tests;

use std::f64::consts::PI;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use self::baro_scale::BaroScale;
pub use self::config::EstimatorConfig;
use self::ekf::{Ekf, Fusion, Nominal, ProcessNoise, Row, idx, unit_row};
use self::history::{History, Past};
use super::control::wrap_pi;
use super::guidance::geo::{GeoPoint, LocalFrame};
use super::sensors::{FlowSample, GpsSample, ImuSample, RangeSample, SensorFrame};
use super::types::VehicleState;

/// The step assumed when `dt_s` is not usable, s.
const NOMINAL_DT_S: f64 = 0.005;
/// Shortest and longest step accepted, s.
const DT_RANGE_S: (f64, f64) = (1e-4, 0.1);
/// Wait at most this long for a magnetometer sample to align the heading, s.
const INIT_MAG_WAIT_S: f64 = 0.1;
/// Consecutive rejections after which a sensor's state variance is re-opened.
const GATE_RESET_COUNT: u32 = 10;
/// Readings this close to a range limit are the sensor's clipped value, not a distance, m.
const RANGE_CLIP_MARGIN_M: f64 = 1e-3;
/// A baro sample pairs with the sonar's height for the scale fit when the sonar was fused
/// this recently (its 20 Hz period and a little), s.
const SONAR_PAIR_S: f64 = 0.06;
/// IMU samples averaged into one drag measurement (0.1 s at 200 Hz).
const DRAG_SAMPLES: u32 = 20;
/// Low-pass gain per drag mean of the bias calibration (a 5 s time constant at 10 Hz).
const DRAG_BIAS_GAIN: f64 = 0.02;
/// Standard deviation of the calibrated drag bias when the filter takes it over, m/s².
const DRAG_BIAS_STD_M_S2: f64 = 0.02;
/// The sonar, back in range after it was lost in flight, is blended in over this long, s.
const SONAR_BLEND_S: f64 = 2.0;
/// … starting with this much extra standard deviation, m.
const SONAR_BLEND_STD_M: f64 = 0.2;
/// Weakest horizontal magnetic field used for heading, gauss.
const MIN_MAG_HORIZONTAL_GAUSS: f64 = 0.02;

/// What the estimator knows about itself.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorStatus {
    /// The attitude has been aligned from the accelerometer (and magnetometer).
    pub initialised: bool,
    /// Roll, pitch and yaw uncertainties are below the config limits.
    pub attitude_valid: bool,
    /// The vertical position uncertainty is below its limit.
    pub altitude_valid: bool,
    /// The horizontal velocity uncertainty is below its limit.
    pub horizontal_valid: bool,
    /// The landed constraints (v = 0, position held, z = 0, gyro calibration) are applied.
    pub landed_constraints: bool,
    /// A magnetometer sample was fused within the aiding timeout.
    pub mag_active: bool,
    /// A barometer sample was fused within the aiding timeout.
    pub baro_active: bool,
    /// A sonar sample was fused within the aiding timeout.
    pub sonar_active: bool,
    /// An optical-flow sample was fused within the aiding timeout.
    pub flow_active: bool,
    /// A GNSS fix was fused within the aiding timeout.
    pub gps_active: bool,
    /// Input values dropped as non-finite or implausible (a count since start).
    pub rejected_inputs: u64,
    /// Steps undone because they would have produced a non-finite state.
    pub recoveries: u32,
}

/// The latest innovation test ratios, innovation² / (gate²·S) with S the innovation
/// variance, of the sensors fused within the aiding timeout (None: not tested lately).
/// Above 1 the sample was rejected (PX4 EKF2's convention); the largest of a step's axes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TestRatios {
    /// Magnetometer heading.
    pub heading: Option<f64>,
    /// Barometric height.
    pub baro: Option<f64>,
    /// Sonar height above the ground.
    pub sonar: Option<f64>,
    /// Optical-flow body velocity (x and y).
    pub flow: Option<f64>,
    /// GNSS position (north, east and down share one gate).
    pub gps_pos: Option<f64>,
    /// GNSS velocity, NED.
    pub gps_vel: Option<f64>,
}

/// The estimator's output for one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// The vehicle state for the controllers (NED, ZYX Euler, Euler rates).
    pub state: VehicleState,
    /// Validity and active aiding sources.
    pub status: EstimatorStatus,
    /// Estimated gyro bias, FRD, rad/s.
    pub gyro_bias_frd_rad_s: [f64; 3],
    /// Estimated accelerometer bias, FRD, m/s².
    pub accel_bias_frd_m_s2: [f64; 3],
    /// Pressure altitude of the ground (z = 0), the calibrated baro reference, m MSL.
    pub baro_ground_alt_m: Option<f64>,
    /// Height above the ground below, m (sonar-referenced or landed; None on baro only).
    pub height_above_ground_m: Option<f64>,
    /// 1σ of the position, NED, m.
    pub pos_std_ned_m: [f64; 3],
    /// 1σ of the velocity, NED, m/s.
    pub vel_std_ned_m_s: [f64; 3],
    /// 1σ of the attitude error about NED x, y, z, rad.
    pub att_std_ned_rad: [f64; 3],
    /// Innovation test ratios of the aiding sensors.
    pub test_ratios: TestRatios,
}

impl Estimate {
    /// True when attitude, altitude and horizontal estimates are all valid (pre-arm check).
    pub fn is_valid(&self) -> bool {
        self.status.initialised
            && self.status.attitude_valid
            && self.status.altitude_valid
            && self.status.horizontal_valid
    }
}

/// Sensors with an innovation gate (index into the rejection counters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Gate {
    Heading,
    Baro,
    Sonar,
    Flow,
    GpsPos,
    GpsVel,
    Tilt,
    GyroCal,
    Drag,
}

impl Gate {
    const COUNT: usize = 9;

    fn index(self) -> usize {
        self as usize
    }
}

/// Aiding sources, for the "active" flags.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct LastFused {
    mag_s: Option<f64>,
    baro_s: Option<f64>,
    sonar_s: Option<f64>,
    flow_s: Option<f64>,
    gps_s: Option<f64>,
    drag_s: Option<f64>,
}

/// The accelerometer samples of the current drag mean, and the calibrated x, y bias.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct DragAccumulator {
    sum_frd_m_s2: Vector3<f64>,
    samples: u32,
    bias_frd_m_s2: [Option<f64>; 2],
    /// The filter estimates the x, y bias (opened at a loss of flow and GNSS in flight).
    open: bool,
}

impl DragAccumulator {
    /// Add a sample; the mean once [`DRAG_SAMPLES`] are in (and start again).
    fn add(&mut self, accel_frd_m_s2: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.sum_frd_m_s2 += accel_frd_m_s2;
        self.samples += 1;
        if self.samples < DRAG_SAMPLES {
            return None;
        }
        let mean = self.sum_frd_m_s2 / f64::from(self.samples);
        self.clear();
        Some(mean)
    }

    fn clear(&mut self) {
        self.sum_frd_m_s2 = Vector3::zeros();
        self.samples = 0;
    }
}

/// Accumulates the first samples until the attitude can be aligned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Alignment {
    accel_sum_frd_m_s2: Vector3<f64>,
    samples: u32,
    waited_s: f64,
}

/// Landed bookkeeping.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Landing {
    previous: bool,
    ever_airborne: bool,
    settle_until_s: f64,
    constrained: bool,
    /// Last time the landed constraints applied, s.
    constrained_s: Option<f64>,
    hold_ned_m: Vector3<f64>,
}

impl Default for Landing {
    fn default() -> Self {
        Self {
            previous: false,
            ever_airborne: false,
            settle_until_s: f64::NEG_INFINITY,
            constrained: false,
            constrained_s: None,
            hold_ned_m: Vector3::zeros(),
        }
    }
}

/// The GNSS local frame: the first fix is the origin of the projection
/// ([`LocalFrame`], the one the mission items use); `offset_ned_m` maps it onto the
/// estimator's frame (averaged while landed, then frozen).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct GpsFrame {
    origin: Option<LocalFrame>,
    offset_sum_ned_m: Vector3<f64>,
    samples: u32,
    frozen: bool,
}

impl GpsFrame {
    fn offset_ned_m(&self) -> Option<Vector3<f64>> {
        (self.samples > 0).then(|| self.offset_sum_ned_m / f64::from(self.samples))
    }
}

/// The state estimator (see the module documentation).
#[derive(Debug, Clone)]
pub struct Estimator {
    config: EstimatorConfig,
    noise: ProcessNoise,
    ekf: Option<Ekf>,
    alignment: Alignment,
    time_s: f64,
    history: History,
    last_imu: Option<ImuSample>,
    last_gyro_frd_rad_s: Vector3<f64>,
    baro_ref_m: Option<f64>,
    baro_scale: BaroScale,
    /// When the sonar came back in range after it was lost in flight, s.
    sonar_back_s: Option<f64>,
    drag: DragAccumulator,
    gps: GpsFrame,
    landing: Landing,
    fused: LastFused,
    rejections: [u32; Gate::COUNT],
    /// Per gate: the filter time of the last test, s, and its ratio (the largest that step).
    test_ratios: [Option<(f64, f64)>; Gate::COUNT],
    rejected_inputs: u64,
    recoveries: u32,
    last: Estimate,
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|c| c.is_finite())
}

impl Estimator {
    /// A filter waiting for its first IMU and magnetometer samples to align.
    pub fn new(config: EstimatorConfig) -> Self {
        let noise = ProcessNoise {
            gyro: config.gyro_noise_rad_s_sqrt_hz.powi(2),
            accel: config.accel_noise_m_s2_sqrt_hz.powi(2),
            gyro_bias: config.gyro_bias_walk_rad_s2_sqrt_hz.powi(2),
            accel_bias: {
                let walk = config.accel_bias_walk_m_s3_sqrt_hz.powi(2);
                let xy = if config.init_accel_bias_xy_std_m_s2 > 0.0 {
                    walk
                } else {
                    0.0
                };
                [xy, xy, walk]
            },
            baro_offset: config.baro_offset_walk_m_sqrt_s.powi(2),
        };
        Self {
            config,
            noise,
            ekf: None,
            alignment: Alignment::default(),
            time_s: 0.0,
            history: History::default(),
            last_imu: None,
            last_gyro_frd_rad_s: Vector3::zeros(),
            baro_ref_m: None,
            baro_scale: BaroScale::default(),
            sonar_back_s: None,
            drag: DragAccumulator::default(),
            gps: GpsFrame::default(),
            landing: Landing::default(),
            fused: LastFused::default(),
            rejections: [0; Gate::COUNT],
            test_ratios: [None; Gate::COUNT],
            rejected_inputs: 0,
            recoveries: 0,
            last: Estimate::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// The latest estimate (the default, invalid estimate before alignment).
    pub fn estimate(&self) -> Estimate {
        self.last
    }

    /// One step: `dt_s` since the previous frame (the first call may pass the nominal
    /// 0.005); `landed` = true while the vehicle is known to rest on the ground (disarmed or
    /// landed), so the filter may apply zero-velocity / ground-height constraints and
    /// calibrate biases.
    pub fn update(&mut self, frame: &SensorFrame, dt_s: f64, landed: bool) -> Estimate {
        let dt = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s.clamp(DT_RANGE_S.0, DT_RANGE_S.1)
        } else {
            self.rejected_inputs += 1;
            NOMINAL_DT_S
        };
        self.time_s += dt;
        let Some(imu) = self.accept_imu(&frame.imu) else {
            self.last = self.make_estimate();
            return self.last;
        };
        let gyro = Vector3::from(imu.gyro_frd_rad_s);
        let accel = Vector3::from(imu.accel_frd_m_s2);
        self.last_gyro_frd_rad_s = gyro;
        if self.ekf.is_none() {
            self.align(frame, &accel, dt, landed);
            self.update_landing(landed);
            self.last = self.make_estimate();
            return self.last;
        }
        let before = self.ekf.clone();
        let fused_before = self.fused;
        if let Some(ekf) = self.ekf.as_mut() {
            ekf.predict(&gyro, &accel, dt, self.config.gravity_m_s2, &self.noise);
        }
        self.update_landing(landed);
        if self.landing.constrained {
            self.fuse_landed(&gyro, &accel, dt);
        } else {
            self.fuse_ground_clamp();
        }
        if let Some(m) = frame.mag_frd_gauss {
            if finite3(&m) {
                self.fuse_heading(&Vector3::from(m));
            } else {
                self.rejected_inputs += 1;
            }
        }
        if let Some(b) = frame.baro {
            if b.pressure_alt_m.is_finite() {
                self.fuse_baro(b.pressure_alt_m);
            } else {
                self.rejected_inputs += 1;
            }
        }
        if let Some(r) = frame.range {
            self.fuse_range(&r);
        }
        if let Some(f) = frame.flow {
            self.fuse_flow(&f);
        }
        if let Some(g) = frame.gps {
            self.fuse_gps(&g);
        }
        self.fuse_drag(&accel);
        if !self.landing.constrained && !self.velocity_aided() {
            self.fuse_gravity(&accel, false);
        }
        let healthy = self.ekf.as_ref().is_some_and(Ekf::is_finite);
        if !healthy {
            self.ekf = before;
            self.fused = fused_before;
            self.recoveries = self.recoveries.saturating_add(1);
        }
        if let Some(ekf) = self.ekf.as_ref() {
            self.history.push(Past {
                time_s: self.time_s,
                att: ekf.x.att,
                vel_ned_m_s: ekf.x.vel_ned_m_s,
                pos_ned_m: ekf.x.pos_ned_m,
            });
        }
        self.last = self.make_estimate();
        self.last
    }

    /// The IMU sample to use: this one if finite and plausible, else the last good one.
    fn accept_imu(&mut self, imu: &ImuSample) -> Option<ImuSample> {
        if imu.is_plausible() {
            self.last_imu = Some(*imu);
        } else {
            self.rejected_inputs += 1;
        }
        self.last_imu
    }

    /// Align the attitude from the mean specific force and the first magnetometer sample.
    fn align(&mut self, frame: &SensorFrame, accel: &Vector3<f64>, dt: f64, landed: bool) {
        let c = self.config;
        let a = &mut self.alignment;
        a.accel_sum_frd_m_s2 += accel;
        a.samples += 1;
        a.waited_s += dt;
        let mag = frame
            .mag_frd_gauss
            .filter(finite3)
            .map(Vector3::from)
            .filter(|m| m.norm() > MIN_MAG_HORIZONTAL_GAUSS);
        if mag.is_none() && a.waited_s < INIT_MAG_WAIT_S {
            return;
        }
        let f = a.accel_sum_frd_m_s2 / f64::from(a.samples.max(1));
        if f.norm() < 0.5 * c.gravity_m_s2 {
            // No usable gravity reference (free fall?): start again.
            self.alignment = Alignment::default();
            return;
        }
        let roll = (-f.y).atan2(-f.z);
        let pitch = f.x.atan2((f.y * f.y + f.z * f.z).sqrt());
        let (yaw, yaw_std) = match mag {
            Some(m) => {
                let mh = UnitQuaternion::from_euler_angles(roll, pitch, 0.0) * m;
                (
                    wrap_pi(c.mag_declination_rad + (-mh.y).atan2(mh.x)),
                    c.init_yaw_std_rad,
                )
            }
            None => (0.0, PI),
        };
        let x = Nominal {
            att: UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            vel_ned_m_s: Vector3::zeros(),
            pos_ned_m: Vector3::zeros(),
            gyro_bias_frd_rad_s: Vector3::zeros(),
            accel_bias_frd_m_s2: Vector3::zeros(),
            baro_offset_m: 0.0,
        };
        // On the ground the origin is exact; started in the air, height and velocity are
        // unknown until the sonar or baro and the flow speak.
        let (vel_std, z_std) = if landed { (0.01, 0.01) } else { (0.5, 2.0) };
        let mut std = Row::zeros();
        std[idx::ATT] = c.init_tilt_std_rad;
        std[idx::ATT + 1] = c.init_tilt_std_rad;
        std[idx::ATT + 2] = yaw_std;
        for i in 0..3 {
            std[idx::VEL + i] = vel_std;
            std[idx::GYRO_BIAS + i] = c.init_gyro_bias_std_rad_s;
        }
        for i in 0..2 {
            std[idx::ACCEL_BIAS + i] = c.init_accel_bias_xy_std_m_s2;
        }
        std[idx::ACCEL_BIAS + 2] = c.init_accel_bias_z_std_m_s2;
        std[idx::POS] = 0.01;
        std[idx::POS + 1] = 0.01;
        std[idx::POS + 2] = z_std;
        std[idx::BARO_OFFSET] = c.init_baro_offset_std_m;
        self.ekf = Some(Ekf::new(x, &std));
    }

    /// Track the landed flag: constraints start at once on the ground before any flight,
    /// and `landed_settle_s` after a touchdown.
    fn update_landing(&mut self, landed: bool) {
        let l = &mut self.landing;
        if !landed && self.ekf.is_some() {
            l.ever_airborne = true;
            self.gps.frozen |= self.gps.samples > 0;
        }
        if landed && !l.previous && l.ever_airborne {
            l.settle_until_s = self.time_s + self.config.landed_settle_s;
        }
        let constrained = landed && self.time_s >= l.settle_until_s;
        if constrained && !l.constrained {
            if let Some(ekf) = self.ekf.as_ref() {
                l.hold_ned_m = Vector3::new(ekf.x.pos_ned_m.x, ekf.x.pos_ned_m.y, 0.0);
            }
        }
        l.constrained = constrained;
        if constrained {
            l.constrained_s = Some(self.time_s);
        }
        l.previous = landed;
    }

    /// Horizontal velocity aiding (flow, GNSS or the rotor drag) fused within the timeout.
    fn velocity_aided(&self) -> bool {
        self.sensor_aided() || self.recent(self.fused.drag_s)
    }

    /// Horizontal velocity aiding by a sensor (flow or GNSS) within the timeout.
    fn sensor_aided(&self) -> bool {
        self.recent(self.fused.flow_s) || self.recent(self.fused.gps_s)
    }

    /// Rotor drag (PX4 EKF2's multirotor drag fusion, `EKF2_DRAG_CTRL` with `EKF2_MCOEF`):
    /// the accelerometer's body x, y specific force is the drag, −k·v_body, plus a bias,
    /// since the thrust acts along body z. The mean over [`DRAG_SAMPLES`] IMU samples is
    /// fused as a measurement of the body velocity, in flight and only without flow or
    /// GNSS; while they aid, the same mean calibrates the bias (f + k·v̂_body, low-passed).
    /// At the loss the calibrated bias becomes the filter's x, y accelerometer-bias states
    /// ([`Ekf::open_accel_bias_xy`]), which the drag mean then keeps up with as the bias
    /// walks; they are closed again on the ground.
    /// Without it a level, blind descent dead-reckons a tilt error that nothing observes.
    fn fuse_drag(&mut self, accel: &Vector3<f64>) {
        let c = self.config;
        if self.landing.constrained || c.drag_1_s <= 0.0 {
            self.drag.clear();
            self.close_drag_bias();
            return;
        }
        let Some(f) = self.drag.add(accel) else {
            return;
        };
        let Some(x) = self.nominal() else { return };
        let r = x.att.to_rotation_matrix().into_inner();
        let v_body = r.transpose() * x.vel_ned_m_s;
        if self.sensor_aided() {
            for axis in 0..2 {
                let sample = f[axis] + c.drag_1_s * v_body[axis];
                let b = &mut self.drag.bias_frd_m_s2[axis];
                *b = Some(b.map_or(sample, |b| b + DRAG_BIAS_GAIN * (sample - b)));
            }
            return;
        }
        // Only once flow or GNSS aided this flight and were lost (not in the take-off's first
        // moments before the flow's first sample).
        if !(self.in_this_flight(self.fused.flow_s) || self.in_this_flight(self.fused.gps_s)) {
            return;
        }
        if !self.drag.open {
            self.open_drag_bias();
        }
        let mut accepted = false;
        for axis in 0..2 {
            let Some(now) = self.nominal() else { return };
            let r = now.att.to_rotation_matrix().into_inner();
            let v_body = r.transpose() * now.vel_ned_m_s;
            let bias = now.accel_bias_frd_m_s2[axis];
            let innovation = (f[axis] - bias) + c.drag_1_s * v_body[axis];
            let mut h = flow_row(&r, &now.vel_ned_m_s, axis) * (-c.drag_1_s);
            h[idx::ACCEL_BIAS + axis] = 1.0;
            if self.fuse_gated(
                Gate::Drag,
                &h,
                innovation,
                c.drag_std_m_s2.powi(2),
                &[idx::VEL, idx::VEL + 1],
            ) == Fusion::Accepted
            {
                accepted = true;
            }
        }
        if accepted {
            self.fused.drag_s = Some(self.time_s);
        }
    }

    /// Hand the calibrated drag bias to the filter as estimated states, so that its drift
    /// in the blind flight is seen (the gyro keeps the tilt, the drag then tells the bias).
    fn open_drag_bias(&mut self) {
        let c = self.config;
        self.drag.open = true;
        if c.init_accel_bias_xy_std_m_s2 > 0.0 {
            return;
        }
        let Some(ekf) = self.ekf.as_mut() else { return };
        let bias =
            [0, 1].map(|a| self.drag.bias_frd_m_s2[a].unwrap_or(ekf.x.accel_bias_frd_m_s2[a]));
        ekf.open_accel_bias_xy(bias, DRAG_BIAS_STD_M_S2, c.gravity_m_s2);
        let walk = c.accel_bias_walk_m_s3_sqrt_hz.powi(2);
        self.noise.accel_bias[0] = walk;
        self.noise.accel_bias[1] = walk;
    }

    /// Back to the configured x, y bias estimation (on the ground).
    fn close_drag_bias(&mut self) {
        if !self.drag.open {
            return;
        }
        self.drag.open = false;
        if self.config.init_accel_bias_xy_std_m_s2 > 0.0 {
            return;
        }
        if let Some(ekf) = self.ekf.as_mut() {
            ekf.close_accel_bias_xy();
        }
        self.noise.accel_bias[0] = 0.0;
        self.noise.accel_bias[1] = 0.0;
    }

    fn recent(&self, t: Option<f64>) -> bool {
        self.recent_within(t, self.config.aiding_timeout_s)
    }

    /// True when `t` came after the landed constraints last applied (in this flight).
    fn in_this_flight(&self, t: Option<f64>) -> bool {
        t.is_some_and(|t| self.landing.constrained_s.is_none_or(|l| t > l))
    }

    /// The test ratios of the gates tested within the aiding timeout.
    fn test_ratios(&self) -> TestRatios {
        let of = |g: Gate| {
            self.test_ratios
                .get(g.index())
                .copied()
                .flatten()
                .filter(|(t, _)| self.recent(Some(*t)))
                .map(|(_, r)| r)
        };
        TestRatios {
            heading: of(Gate::Heading),
            baro: of(Gate::Baro),
            sonar: of(Gate::Sonar),
            flow: of(Gate::Flow),
            gps_pos: of(Gate::GpsPos),
            gps_vel: of(Gate::GpsVel),
        }
    }

    fn recent_within(&self, t: Option<f64>, age_s: f64) -> bool {
        t.is_some_and(|t| self.time_s - t <= age_s)
    }

    /// Fuse one scalar through the gate of `gate`; after [`GATE_RESET_COUNT`] rejections in
    /// a row the variances of `reopen` grow by the innovation² and the sample is fused.
    fn fuse_gated(
        &mut self,
        gate: Gate,
        h: &Row,
        innovation: f64,
        variance: f64,
        reopen: &[usize],
    ) -> Fusion {
        let gate_std = Some(self.config.innovation_gate_std);
        let Some(ekf) = self.ekf.as_mut() else {
            return Fusion::Rejected;
        };
        let Some(count) = self.rejections.get_mut(gate.index()) else {
            return Fusion::Rejected;
        };
        let (fusion, ratio) = ekf.fuse_tested(h, innovation, variance, gate_std);
        if let (Some(r), Some(slot)) = (ratio, self.test_ratios.get_mut(gate.index())) {
            *slot = Some(match *slot {
                Some((t, prev)) if t == self.time_s => (t, prev.max(r)),
                _ => (self.time_s, r),
            });
        }
        match fusion {
            Fusion::Accepted => {
                *count = 0;
                Fusion::Accepted
            }
            Fusion::Rejected => {
                *count += 1;
                if *count >= GATE_RESET_COUNT && innovation.is_finite() {
                    *count = 0;
                    for &i in reopen {
                        ekf.inflate(i, innovation * innovation);
                    }
                    ekf.fuse(h, innovation, variance, None)
                } else {
                    Fusion::Rejected
                }
            }
        }
    }

    /// Fuse without a gate (constraints).
    fn fuse_always(&mut self, h: &Row, innovation: f64, variance: f64) {
        if let Some(ekf) = self.ekf.as_mut() {
            let _ = ekf.fuse(h, innovation, variance, None);
        }
    }

    fn nominal(&self) -> Option<Nominal> {
        self.ekf.as_ref().map(|e| e.x)
    }

    /// Landed: zero velocity, position hold, z = 0, gravity direction, gyro at rest = bias.
    fn fuse_landed(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt: f64) {
        let c = self.config;
        let hold = self.landing.hold_ned_m;
        for i in 0..3 {
            let Some(x) = self.nominal() else { return };
            self.fuse_always(
                &unit_row(idx::VEL + i),
                -x.vel_ned_m_s[i],
                c.landed_vel_std_m_s.powi(2),
            );
            let Some(x) = self.nominal() else { return };
            self.fuse_always(
                &unit_row(idx::POS + i),
                hold[i] - x.pos_ned_m[i],
                c.landed_pos_std_m.powi(2),
            );
        }
        let gyro_var = self.noise.gyro / dt;
        for i in 0..3 {
            let Some(x) = self.nominal() else { return };
            let _ = self.fuse_gated(
                Gate::GyroCal,
                &unit_row(idx::GYRO_BIAS + i),
                gyro[i] - x.gyro_bias_frd_rad_s[i],
                gyro_var,
                &[idx::GYRO_BIAS + i],
            );
        }
        self.fuse_gravity(accel, true);
    }

    /// In flight the vehicle cannot be below the take-off floor (z > 0). A touchdown stops
    /// the vehicle without an impulse the IMU would see (a kinematic ground, or a soft
    /// landing gear), so height and sinking speed are reset to the floor rather than fused:
    /// a fusion would blame the jump on the accelerometer bias.
    fn fuse_ground_clamp(&mut self) {
        let c = self.config;
        let Some(ekf) = self.ekf.as_mut() else { return };
        if ekf.x.pos_ned_m.z > 0.0 {
            ekf.reset(idx::POS + 2, 0.0, c.landed_pos_std_m.powi(2));
            if ekf.x.vel_ned_m_s.z > 0.0 {
                ekf.reset(idx::VEL + 2, 0.0, c.landed_vel_std_m_s.powi(2));
            }
        }
    }

    /// The accelerometer as a gravity reference: R̂·f/|f| should point up (−z).
    fn fuse_gravity(&mut self, accel: &Vector3<f64>, landed: bool) {
        let c = self.config;
        let Some(x) = self.nominal() else { return };
        let f = accel - x.accel_bias_frd_m_s2;
        let norm = f.norm();
        let deviation = (norm - c.gravity_m_s2).abs();
        if norm.is_nan()
            || norm <= 0.5 * c.gravity_m_s2
            || (!landed && deviation > c.accel_tilt_gate_m_s2)
        {
            return;
        }
        let std = if landed {
            c.accel_tilt_landed_std_rad
        } else {
            c.accel_tilt_std_rad + deviation / c.gravity_m_s2
        };
        let r = x.att.to_rotation_matrix().into_inner();
        let u = r * f / norm;
        // North component: u_N = δθ_E + (R̂ δb_a)_N/|f|; east: u_E = −δθ_N + (R̂ δb_a)_E/|f|.
        let mut h_n = Row::zeros();
        h_n[idx::ATT + 1] = 1.0;
        let mut h_e = Row::zeros();
        h_e[idx::ATT] = -1.0;
        for j in 0..3 {
            h_n[idx::ACCEL_BIAS + j] = r[(0, j)] / norm;
            h_e[idx::ACCEL_BIAS + j] = r[(1, j)] / norm;
        }
        let reopen = [idx::ATT, idx::ATT + 1];
        let _ = self.fuse_gated(Gate::Tilt, &h_n, u.x, std * std, &reopen);
        // Re-evaluate the east component about the corrected attitude.
        let Some(x) = self.nominal() else { return };
        let r = x.att.to_rotation_matrix().into_inner();
        let f = accel - x.accel_bias_frd_m_s2;
        let u = r * f / f.norm();
        let _ = self.fuse_gated(Gate::Tilt, &h_e, u.y, std * std, &reopen);
    }

    /// Magnetometer heading: the horizontal direction of R̂·m should be the declination.
    fn fuse_heading(&mut self, mag_frd_gauss: &Vector3<f64>) {
        let c = self.config;
        let Some(x) = self.nominal() else { return };
        let m = x.att * mag_frd_gauss;
        let mh2 = m.x * m.x + m.y * m.y;
        if mh2 < MIN_MAG_HORIZONTAL_GAUSS.powi(2) {
            return;
        }
        let innovation = wrap_pi(c.mag_declination_rad - m.y.atan2(m.x));
        // The heading corrects yaw only (as PX4's heading fusion). Its exact Jacobian also
        // has −tan(inclination)·(cos δ, sin δ) on the tilt about the horizontal field, but a
        // yaw error and that tilt are then only told apart by the accelerometer-bias prior,
        // and a large initial error leaves them split wrongly for good; a magnetometer is
        // also the sensor least to be trusted with roll and pitch. The tilt-compensation
        // error (about 2·tilt error at this inclination) is left in the heading noise.
        let h = unit_row(idx::ATT + 2);
        let variance = c.mag_heading_std_rad.powi(2);
        if self.fuse_gated(Gate::Heading, &h, innovation, variance, &[idx::ATT + 2])
            == Fusion::Accepted
        {
            self.fused.mag_s = Some(self.time_s);
        }
    }

    /// Barometer: (pressure altitude − reference)·scale = −z + offset. The reference is the
    /// first sample; the offset state absorbs the difference (while landed, z = 0 is known,
    /// so its estimate is the running mean of the pressure altitude minus the reference).
    /// The scale is [`BaroScale::factor`], fitted while the sonar holds the height in flight.
    fn fuse_baro(&mut self, pressure_alt_m: f64) {
        let Some(x) = self.nominal() else { return };
        let reference = *self
            .baro_ref_m
            .get_or_insert(pressure_alt_m + x.pos_ned_m.z);
        let baro_m = pressure_alt_m - reference;
        if !self.landing.constrained && self.recent_within(self.fused.sonar_s, SONAR_PAIR_S) {
            self.baro_scale.add(-x.pos_ned_m.z, baro_m);
        }
        let innovation = baro_m * self.baro_scale.factor() - (-x.pos_ned_m.z + x.baro_offset_m);
        let mut h = Row::zeros();
        h[idx::POS + 2] = -1.0;
        h[idx::BARO_OFFSET] = 1.0;
        let variance = self.config.baro_std_m.powi(2);
        if self.fuse_gated(Gate::Baro, &h, innovation, variance, &[idx::BARO_OFFSET])
            == Fusion::Accepted
        {
            self.fused.baro_s = Some(self.time_s);
        }
    }

    /// Sonar: distance along body z, strictly inside the sensor's range (a reading at a
    /// limit is the clipped value), z = −d·cφcθ over flat ground.
    fn fuse_range(&mut self, range: &RangeSample) {
        let c = self.config;
        if !(range.distance_m.is_finite()
            && range.min_distance_m.is_finite()
            && range.max_distance_m.is_finite())
        {
            self.rejected_inputs += 1;
            return;
        }
        if self.landing.constrained
            || range.distance_m <= range.min_distance_m + RANGE_CLIP_MARGIN_M
            || range.distance_m >= range.max_distance_m - RANGE_CLIP_MARGIN_M
        {
            return;
        }
        let Some(x) = self.nominal() else { return };
        let tilt_cos = x.att.to_rotation_matrix().into_inner()[(2, 2)];
        if tilt_cos < c.sonar_max_tilt_rad.cos() {
            return;
        }
        let innovation = -range.distance_m * tilt_cos - x.pos_ned_m.z;
        // Back in range after flying on the baro (not after a landing): blend the sonar in
        // over SONAR_BLEND_S, its variance inflated by (SONAR_BLEND_STD_M·(1 − age/T))², so
        // that the baro's error is taken out gradually, not as a step.
        if self.in_this_flight(self.fused.sonar_s) && !self.recent(self.fused.sonar_s) {
            self.sonar_back_s = Some(self.time_s);
        }
        let blend = self
            .sonar_back_s
            .map_or(0.0, |t| (1.0 - (self.time_s - t) / SONAR_BLEND_S).max(0.0));
        let variance = c.sonar_std_m.powi(2) + (SONAR_BLEND_STD_M * blend).powi(2);
        if self.fuse_gated(
            Gate::Sonar,
            &unit_row(idx::POS + 2),
            innovation,
            variance,
            &[idx::POS + 2],
        ) == Fusion::Accepted
        {
            self.fused.sonar_s = Some(self.time_s);
        }
    }

    /// Optical flow: body-frame velocity from the gyro-compensated flow rates and the
    /// distance along the optical axis, compared with the mean estimated body velocity over
    /// the sample's integration window.
    fn fuse_flow(&mut self, flow: &FlowSample) {
        let c = self.config;
        let dt = flow.integration_time_s;
        let values_ok = flow.integrated_xy_rad.iter().all(|v| v.is_finite())
            && flow.integrated_gyro_xy_rad.iter().all(|v| v.is_finite())
            && dt.is_finite();
        if !values_ok {
            self.rejected_inputs += 1;
            return;
        }
        if self.landing.constrained || flow.quality < c.flow_min_quality.max(1) || dt <= 1e-3 {
            return;
        }
        let Some(ekf) = self.ekf.as_ref() else { return };
        let x = ekf.x;
        let height = -x.pos_ned_m.z;
        if height < c.flow_min_height_m || ekf.std(idx::POS + 2) > c.valid_alt_std_m {
            return;
        }
        let (roll, pitch, _) = x.att.euler_angles();
        let gyro_rate = [
            flow.integrated_gyro_xy_rad[0] / dt - x.gyro_bias_frd_rad_s.x,
            flow.integrated_gyro_xy_rad[1] / dt - x.gyro_bias_frd_rad_s.y,
        ];
        if roll.abs() > c.flow_max_tilt_rad
            || pitch.abs() > c.flow_max_tilt_rad
            || gyro_rate.iter().any(|w| w.abs() > c.flow_max_rate_rad_s)
        {
            return;
        }
        let r = x.att.to_rotation_matrix().into_inner();
        let distance = height / r[(2, 2)].max(0.1);
        // flow_x = (p − vy/d)·Δt, flow_y = (q + vx/d)·Δt.
        let measured = [
            distance * (flow.integrated_xy_rad[1] / dt - gyro_rate[1]),
            -distance * (flow.integrated_xy_rad[0] / dt - gyro_rate[0]),
        ];
        // Mean predicted body velocity over (t − Δt, t]: past posteriors and the current prior.
        let mut sum = r.transpose() * x.vel_ned_m_s;
        let mut n = 1.0;
        for past in self.history.newest_first() {
            if past.time_s <= self.time_s - dt + 1e-9 {
                break;
            }
            sum += past.att.inverse() * past.vel_ned_m_s;
            n += 1.0;
        }
        let predicted_mean = sum / n;
        let variance = (distance * c.flow_rate_std_rad_s).powi(2);
        let mut accepted = false;
        for axis in 0..2 {
            let Some(now) = self.nominal() else { return };
            let r = now.att.to_rotation_matrix().into_inner();
            // Shift the window mean by how far the current estimate moved since it was taken.
            let current = r.transpose() * now.vel_ned_m_s;
            let shift = current - r.transpose() * x.vel_ned_m_s;
            let innovation = measured[axis] - (predicted_mean[axis] + shift[axis]);
            let h = flow_row(&r, &now.vel_ned_m_s, axis);
            if self.fuse_gated(
                Gate::Flow,
                &h,
                innovation,
                variance,
                &[idx::VEL, idx::VEL + 1],
            ) == Fusion::Accepted
            {
                accepted = true;
            }
        }
        if accepted {
            self.fused.flow_s = Some(self.time_s);
        }
    }

    /// GNSS (only with `use_gps`): position and velocity against the estimate of the time
    /// the fix describes.
    fn fuse_gps(&mut self, gps: &GpsSample) {
        let c = self.config;
        if !c.use_gps {
            return;
        }
        let values_ok = gps.lat_deg.is_finite()
            && gps.lon_deg.is_finite()
            && gps.alt_amsl_m.is_finite()
            && finite3(&gps.vel_ned_m_s)
            && gps.lat_deg.abs() <= 90.0;
        if !values_ok {
            self.rejected_inputs += 1;
            return;
        }
        if !gps.has_3d_fix() {
            return;
        }
        let fix = GeoPoint {
            lat_deg: gps.lat_deg,
            lon_deg: gps.lon_deg,
            alt_amsl_m: gps.alt_amsl_m,
        };
        let frame = *self.gps.origin.get_or_insert_with(|| LocalFrame::new(fix));
        let local = Vector3::from(frame.to_ned(fix));
        let Some(now) = self.nominal() else { return };
        let past = self
            .history
            .nearest(self.time_s - c.gps_delay_s)
            .unwrap_or(Past {
                time_s: self.time_s,
                att: now.att,
                vel_ned_m_s: now.vel_ned_m_s,
                pos_ned_m: now.pos_ned_m,
            });
        if self.landing.constrained {
            // Landed: the fixes only calibrate the map from the GNSS frame to ours.
            if !self.gps.frozen {
                self.gps.offset_sum_ned_m += local - past.pos_ned_m;
                self.gps.samples += 1;
            }
            return;
        }
        if self.gps.samples == 0 {
            // Never landed with a fix: the first fix defines the map.
            self.gps.offset_sum_ned_m = local - past.pos_ned_m;
            self.gps.samples = 1;
        }
        self.gps.frozen = true;
        let Some(offset) = self.gps.offset_ned_m() else {
            return;
        };
        let pos_var = [
            gps.eph_m.max(0.01).powi(2),
            gps.eph_m.max(0.01).powi(2),
            gps.epv_m.max(0.01).powi(2),
        ]
        .map(|v| if v.is_finite() { v } else { 100.0 });
        let mut accepted = false;
        for i in 0..3 {
            // Correct the delayed innovation by how far the estimate moved since.
            let Some(x) = self.nominal() else { return };
            let moved = x.pos_ned_m[i] - now.pos_ned_m[i];
            let innovation = local[i] - offset[i] - (past.pos_ned_m[i] + moved);
            accepted |= self.fuse_gated(
                Gate::GpsPos,
                &unit_row(idx::POS + i),
                innovation,
                pos_var[i],
                &[idx::POS + i],
            ) == Fusion::Accepted;
        }
        for i in 0..3 {
            let Some(x) = self.nominal() else { return };
            let moved = x.vel_ned_m_s[i] - now.vel_ned_m_s[i];
            let innovation = gps.vel_ned_m_s[i] - (past.vel_ned_m_s[i] + moved);
            accepted |= self.fuse_gated(
                Gate::GpsVel,
                &unit_row(idx::VEL + i),
                innovation,
                c.gps_vel_std_m_s.powi(2),
                &[idx::VEL + i],
            ) == Fusion::Accepted;
        }
        if accepted {
            self.fused.gps_s = Some(self.time_s);
        }
    }

    /// The estimate from the current filter state.
    fn make_estimate(&self) -> Estimate {
        let c = self.config;
        let status_base = EstimatorStatus {
            rejected_inputs: self.rejected_inputs,
            recoveries: self.recoveries,
            ..EstimatorStatus::default()
        };
        let Some(ekf) = self.ekf.as_ref() else {
            return Estimate {
                status: status_base,
                ..Estimate::default()
            };
        };
        let x = &ekf.x;
        let (roll, pitch, yaw) = x.att.euler_angles();
        let omega = self.last_gyro_frd_rad_s - x.gyro_bias_frd_rad_s;
        let constrained = self.landing.constrained;
        let (pos, vel) = if constrained {
            (self.landing.hold_ned_m, Vector3::zeros())
        } else {
            (x.pos_ned_m, x.vel_ned_m_s)
        };
        let std3 = |o: usize| [ekf.std(o), ekf.std(o + 1), ekf.std(o + 2)];
        let att_std = std3(idx::ATT);
        let vel_std = std3(idx::VEL);
        let tilt_std = att_std[0].hypot(att_std[1]);
        let sonar_active = self.recent(self.fused.sonar_s);
        let altitude_valid = ekf.std(idx::POS + 2) < c.valid_alt_std_m;
        let status = EstimatorStatus {
            initialised: true,
            attitude_valid: tilt_std < c.valid_tilt_std_rad && att_std[2] < c.valid_yaw_std_rad,
            altitude_valid,
            horizontal_valid: vel_std[0].max(vel_std[1]) < c.valid_vel_std_m_s
                && (constrained
                    || [
                        self.fused.flow_s,
                        self.fused.gps_s,
                        self.landing.constrained_s,
                    ]
                    .into_iter()
                    .any(|t| self.recent_within(t, c.max_dead_reckoning_s))),
            landed_constraints: constrained,
            mag_active: self.recent(self.fused.mag_s),
            baro_active: self.recent(self.fused.baro_s),
            sonar_active,
            flow_active: self.recent(self.fused.flow_s),
            gps_active: self.recent(self.fused.gps_s),
            ..status_base
        };
        let height = (-pos.z).max(0.0);
        Estimate {
            state: VehicleState {
                pos_ned_m: pos.into(),
                vel_ned_m_s: vel.into(),
                euler_rad: [roll, pitch, yaw],
                euler_rate_rad_s: euler_rates(roll, pitch, &omega),
            },
            status,
            gyro_bias_frd_rad_s: x.gyro_bias_frd_rad_s.into(),
            accel_bias_frd_m_s2: x.accel_bias_frd_m_s2.into(),
            baro_ground_alt_m: self.baro_ref_m.map(|r| r + x.baro_offset_m),
            height_above_ground_m: (altitude_valid && (sonar_active || constrained))
                .then_some(height),
            pos_std_ned_m: std3(idx::POS),
            vel_std_ned_m_s: vel_std,
            att_std_ned_rad: att_std,
            test_ratios: self.test_ratios(),
        }
    }
}

/// H of the flow's body-velocity component `axis` (0 = x, 1 = y): v_b = R̂ᵀ v + R̂ᵀ[v]× δθ.
fn flow_row(r: &Matrix3<f64>, vel_ned_m_s: &Vector3<f64>, axis: usize) -> Row {
    let rt = r.transpose();
    let att = rt * ekf::skew(vel_ned_m_s);
    let mut h = Row::zeros();
    for j in 0..3 {
        h[idx::VEL + j] = rt[(axis, j)];
        h[idx::ATT + j] = att[(axis, j)];
    }
    h
}

/// ZYX Euler-angle rates from the body rates: φ̇ = p + (q sφ + r cφ) tθ, θ̇ = q cφ − r sφ,
/// ψ̇ = (q sφ + r cφ)/cθ (cθ kept away from 0).
fn euler_rates(roll: f64, pitch: f64, omega_frd_rad_s: &Vector3<f64>) -> [f64; 3] {
    let (sr, cr) = roll.sin_cos();
    let cp = pitch.cos();
    let cp = if cp.abs() < 1e-6 {
        1e-6_f64.copysign(cp)
    } else {
        cp
    };
    let (p, q, r) = (omega_frd_rad_s.x, omega_frd_rad_s.y, omega_frd_rad_s.z);
    let qr = q * sr + r * cr;
    [p + qr * pitch.sin() / cp, q * cr - r * sr, qr / cp]
}
