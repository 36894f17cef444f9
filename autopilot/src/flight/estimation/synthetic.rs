//! A deterministic synthetic sensor generator for the estimator's tests: a prescribed truth
//! trajectory sampled at the simulator's rates with its noise figures (own seeded
//! xorshift64* + Box–Muller, no crates).
//!
//! The flight: 1 s on the ground, a 3 s climb to 1 m, 10 s of hover with slow horizontal
//! sinusoids (10 cm north over 3 s, 6 cm east over 4.5 s: up to 0.44 m/s², a 2.5° tilt) and
//! a small yaw swing, a descent at 0.2 m/s ending in a touchdown that stops the vehicle
//! at once (as the simulator's kinematic ground does, with no impulse on the IMU), and 1.75 s
//! on the ground. The attitude is the thrust direction the acceleration needs (with linear
//! drag 0.16 1/s), so the accelerometer reads thrust and drag, never "gravity", in flight.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::sensors::{
    BaroSample, FlowSample, GpsSample, ImuSample, RangeSample, SensorFrame,
};

/// Control step, s.
pub const DT_S: f64 = 0.005;
/// Gravity, m/s².
pub const G: f64 = 9.81;
/// Take-off time, s.
pub const TAKEOFF_S: f64 = 1.0;
/// End of the climb, s.
pub const CLIMB_END_S: f64 = 4.0;
/// End of the hover, s.
pub const HOVER_END_S: f64 = 14.0;
/// Touchdown time, s.
pub const TOUCHDOWN_S: f64 = 19.25;
/// End of the run, s.
pub const END_S: f64 = 21.0;
/// Earth's field, NED, gauss.
pub const MAG_NED_GAUSS: [f64; 3] = [0.21, 0.0, 0.43];
/// Pressure altitude of the ground, m.
pub const GROUND_ALT_M: f64 = 488.0;
const HOME_LAT_DEG: f64 = 47.397742;
const HOME_LON_DEG: f64 = 8.545594;
const DRAG_PER_S: f64 = 0.16;
const YAW0_RAD: f64 = 0.3;

/// xorshift64* with a Box–Muller normal.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    /// A generator from `seed` (any value).
    pub fn new(seed: u64) -> Self {
        let mut r = Self {
            state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            spare: None,
        };
        for _ in 0..8 {
            r.next_u64();
        }
        r
    }

    fn next_u64(&mut self) -> u64 {
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let a = 2.0 * std::f64::consts::PI * u2;
        self.spare = Some(r * a.sin());
        r * a.cos()
    }

    fn vec3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

/// The sensor noise of a run (defaults: the simulator's figures).
#[derive(Debug, Clone, Copy)]
pub struct Noise {
    pub accel_density: f64,
    pub gyro_density: f64,
    pub accel_bias_walk: f64,
    pub gyro_bias_walk: f64,
    pub accel_bias_frd: Vector3<f64>,
    pub gyro_bias_frd: Vector3<f64>,
    pub mag_std: f64,
    pub baro_std: f64,
    pub sonar_std: f64,
    pub flow_rate_std: f64,
    pub gps_pos_std: [f64; 3],
    pub gps_vel_std: f64,
}

impl Default for Noise {
    fn default() -> Self {
        Self {
            accel_density: 6.37e-3,
            gyro_density: 8.7266e-4,
            accel_bias_walk: 6.0e-3,
            gyro_bias_walk: 3.879e-5,
            accel_bias_frd: Vector3::new(0.02, -0.015, 0.03),
            gyro_bias_frd: Vector3::new(0.006, -0.005, 0.004),
            mag_std: 0.005,
            baro_std: 0.086,
            sonar_std: 0.005,
            flow_rate_std: 0.05,
            gps_pos_std: [0.3, 0.3, 0.5],
            gps_vel_std: 0.05,
        }
    }
}

/// The truth at one instant.
#[derive(Debug, Clone, Copy)]
pub struct Truth {
    pub time_s: f64,
    pub pos_ned_m: Vector3<f64>,
    pub vel_ned_m_s: Vector3<f64>,
    pub att: UnitQuaternion<f64>,
    pub rate_frd_rad_s: Vector3<f64>,
    pub specific_force_frd_m_s2: Vector3<f64>,
    pub on_ground: bool,
}

/// One step of a run: the frame, the truth and the flight stack's `landed` flag.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    pub frame: SensorFrame,
    pub truth: Truth,
    pub landed: bool,
    /// The gyro bias in the IMU sample, FRD, rad/s.
    pub gyro_bias_frd_rad_s: Vector3<f64>,
    /// The accelerometer bias in the IMU sample, FRD, m/s².
    pub accel_bias_frd_m_s2: Vector3<f64>,
}

/// Quintic smooth step 0 → 1 on [0, 1] (zero slope and curvature at both ends).
fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

/// ∫₀ˣ smooth.
fn smooth_integral(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x.powi(4) * (2.5 - 3.0 * x + x * x)
}

/// Height above the ground, m.
fn height(t: f64) -> f64 {
    if t < TAKEOFF_S {
        0.0
    } else if t < CLIMB_END_S {
        smooth((t - TAKEOFF_S) / (CLIMB_END_S - TAKEOFF_S))
    } else if t < HOVER_END_S {
        1.0
    } else {
        let tau = t - HOVER_END_S;
        let h = if tau < 0.5 {
            1.0 - 0.1 * smooth_integral(tau / 0.5)
        } else {
            0.95 - 0.2 * (tau - 0.5)
        };
        h.max(0.0)
    }
}

/// The hover envelope (0 outside the hover, 1 in its middle).
fn envelope(t: f64) -> f64 {
    smooth(t - CLIMB_END_S) * smooth(HOVER_END_S - t)
}

fn position(t: f64) -> Vector3<f64> {
    let w = envelope(t);
    let s = t - CLIMB_END_S;
    Vector3::new(
        0.1 * w * (2.0 * std::f64::consts::PI * s / 3.0).sin(),
        0.06 * w * (2.0 * std::f64::consts::PI * s / 4.5).sin(),
        -height(t),
    )
}

fn yaw(t: f64) -> f64 {
    YAW0_RAD + 0.15 * envelope(t) * (0.6 * (t - CLIMB_END_S)).sin()
}

fn on_ground(t: f64) -> bool {
    !(TAKEOFF_S..TOUCHDOWN_S).contains(&t)
}

/// Velocity and acceleration by central differences of the analytic position.
fn kinematics(t: f64) -> (Vector3<f64>, Vector3<f64>) {
    if on_ground(t) {
        return (Vector3::zeros(), Vector3::zeros());
    }
    let h = 1e-3;
    let (pm, p0, pp) = (position(t - h), position(t), position(t + h));
    ((pp - pm) / (2.0 * h), (pp - 2.0 * p0 + pm) / (h * h))
}

/// The attitude that points the thrust along the needed force, with yaw `yaw(t)`.
fn attitude(t: f64) -> UnitQuaternion<f64> {
    if on_ground(t) {
        return UnitQuaternion::from_euler_angles(0.0, 0.0, yaw(t));
    }
    let (v, a) = kinematics(t);
    let thrust = a - Vector3::new(0.0, 0.0, G) + v * DRAG_PER_S;
    let bz = -thrust.normalize();
    let psi = yaw(t);
    let xc = Vector3::new(psi.cos(), psi.sin(), 0.0);
    let by = bz.cross(&xc).normalize();
    let bx = by.cross(&bz);
    let m = Matrix3::from_columns(&[bx, by, bz]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// The truth at `t`.
pub fn truth(t: f64) -> Truth {
    let (vel, acc) = kinematics(t);
    let att = attitude(t);
    let h = 1e-4;
    let rate = if on_ground(t) {
        Vector3::zeros()
    } else {
        (attitude(t - h).inverse() * attitude(t + h)).scaled_axis() / (2.0 * h)
    };
    let f_ned = acc - Vector3::new(0.0, 0.0, G);
    Truth {
        time_s: t,
        pos_ned_m: position(t),
        vel_ned_m_s: vel,
        att,
        rate_frd_rad_s: rate,
        specific_force_frd_m_s2: att.inverse() * f_ned,
        on_ground: on_ground(t),
    }
}

fn to_geodetic(p: &Vector3<f64>) -> (f64, f64, f64) {
    let home = LocalFrame::new(GeoPoint {
        lat_deg: HOME_LAT_DEG,
        lon_deg: HOME_LON_DEG,
        alt_amsl_m: GROUND_ALT_M,
    });
    let g = home.to_geo([p.x, p.y, p.z]);
    (g.lat_deg, g.lon_deg, g.alt_amsl_m)
}

/// All steps of the flight with `noise` and `seed`.
pub fn flight(seed: u64, noise: &Noise) -> Vec<Step> {
    let mut rng = Rng::new(seed);
    let steps = (END_S / DT_S).round() as usize;
    let mut accel_bias = noise.accel_bias_frd;
    let mut gyro_bias = noise.gyro_bias_frd;
    let accel_std = noise.accel_density / DT_S.sqrt();
    let gyro_std = noise.gyro_density / DT_S.sqrt();
    let mut flow_acc = [0.0; 2];
    let mut flow_gyro = [0.0; 2];
    let mut out = Vec::with_capacity(steps);
    for k in 1..=steps {
        let t = k as f64 * DT_S;
        let tr = truth(t);
        accel_bias += -accel_bias * (DT_S / 300.0) + rng.vec3(noise.accel_bias_walk * DT_S.sqrt());
        gyro_bias += rng.vec3(noise.gyro_bias_walk * DT_S.sqrt());
        let accel = tr.specific_force_frd_m_s2 + accel_bias + rng.vec3(accel_std);
        let gyro = tr.rate_frd_rad_s + gyro_bias + rng.vec3(gyro_std);
        let r = tr.att.to_rotation_matrix().into_inner();
        let h = -tr.pos_ned_m.z;
        let distance = h / r[(2, 2)];
        let mut frame = SensorFrame {
            time_us: (t * 1e6).round() as u64,
            imu: ImuSample {
                accel_frd_m_s2: accel.into(),
                gyro_frd_rad_s: gyro.into(),
            },
            ..SensorFrame::default()
        };
        if k % 2 == 0 {
            let m = tr.att.inverse() * Vector3::from(MAG_NED_GAUSS) + rng.vec3(noise.mag_std);
            frame.mag_frd_gauss = Some(m.into());
        }
        if k % 4 == 0 {
            let alt = GROUND_ALT_M + h + noise.baro_std * rng.normal();
            frame.baro = Some(BaroSample {
                pressure_pa: 101_325.0 - 11.6 * alt,
                pressure_alt_m: alt,
                temperature_c: 20.0,
            });
        }
        if k % 10 == 0 {
            frame.range = Some(RangeSample {
                distance_m: (distance + noise.sonar_std * rng.normal()).clamp(0.02, 4.0),
                min_distance_m: 0.02,
                max_distance_m: 4.0,
            });
        }
        // Flow accumulates every step and is sent every 8 (25 Hz).
        let vb = tr.att.inverse() * tr.vel_ned_m_s;
        let (tx, ty) = if distance > 0.01 {
            (-vb.y / distance, vb.x / distance)
        } else {
            (0.0, 0.0)
        };
        flow_acc[0] += (tr.rate_frd_rad_s.x + tx) * DT_S;
        flow_acc[1] += (tr.rate_frd_rad_s.y + ty) * DT_S;
        flow_gyro[0] += gyro.x * DT_S;
        flow_gyro[1] += gyro.y * DT_S;
        if k % 8 == 0 {
            let window = 8.0 * DT_S;
            let good = !tr.on_ground && h >= 0.05;
            frame.flow = Some(FlowSample {
                integrated_xy_rad: [
                    flow_acc[0] + noise.flow_rate_std * window * rng.normal(),
                    flow_acc[1] + noise.flow_rate_std * window * rng.normal(),
                ],
                integrated_gyro_xy_rad: flow_gyro,
                integration_time_s: window,
                quality: if good { 255 } else { 0 },
                distance_m: distance,
            });
            flow_acc = [0.0; 2];
            flow_gyro = [0.0; 2];
        }
        if k % 20 == 0 && t > 0.1 {
            let old = truth(t - 0.1);
            let p = old.pos_ned_m
                + Vector3::new(
                    noise.gps_pos_std[0] * rng.normal(),
                    noise.gps_pos_std[1] * rng.normal(),
                    noise.gps_pos_std[2] * rng.normal(),
                );
            let (lat, lon, alt) = to_geodetic(&p);
            frame.gps = Some(GpsSample {
                fix_type: 3,
                lat_deg: lat,
                lon_deg: lon,
                alt_amsl_m: alt,
                vel_ned_m_s: (old.vel_ned_m_s + rng.vec3(noise.gps_vel_std)).into(),
                eph_m: noise.gps_pos_std[0],
                epv_m: noise.gps_pos_std[2],
                satellites: 10,
            });
        }
        // The commander declares touchdown a little before the truth stops (height < 4 cm).
        let landed = t < TAKEOFF_S || (t > HOVER_END_S && h < 0.04);
        out.push(Step {
            frame,
            truth: tr,
            landed,
            gyro_bias_frd_rad_s: gyro_bias,
            accel_bias_frd_m_s2: accel_bias,
        });
    }
    out
}
