//! The simulated world: the Mambo rigid body in its wind and atmosphere, and its sensors,
//! as one pure, clock-free pipeline stepped by the control period.
//!
//! One [`World::step`]: hold the four motor commands for one control period (5 ms by
//! default); run `physics_substeps` RK4 sub-steps (5 × 1 ms), evaluating the wind and
//! disturbance at each sub-step's start; advance the simulated time by exactly the control
//! period (kept as an integer count of µs); then sample the sensors due at the new time.
//! Sensor k-th-step schedule: the IMU every step; the others every `control rate / rate_hz`
//! steps, at the steps whose index is a multiple of that (t = 0 included, except the optical
//! flow, whose first sample closes the first full interval). The world file is
//! `config/world/mambo.toml` ([`WorldFile`]); the seed comes from the command line.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::airframe::MamboAirframe;
use crate::environment::atmosphere::{Atmosphere, AtmosphereConfig};
use crate::environment::perturbation::BodyScale;
use crate::environment::wind::{Wind, WindConfig, WindKind, WindSection};
use crate::model::rigid_body::{RigidBody, RigidBodyState};
use crate::sensors::baro::Baro;
use crate::sensors::flow::Flow;
use crate::sensors::gps::{Gps, HomeConfig};
use crate::sensors::imu::Imu;
use crate::sensors::mag::Mag;
use crate::sensors::sonar::Sonar;
use crate::sensors::{
    BaroReading, FlowReading, GpsReading, ImuReading, RangeReading, SensorsConfig, TruthSnapshot,
};
use config_loader::{ConfigError, Validator, load_toml};

/// Why a world could not be built.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// A configuration file or value is wrong (the message names the file and key).
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// The `[initial]` section: where the vehicle starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// Start position, NED, m (z = 0 is on the ground).
    pub pos_ned_m: [f64; 3],
    /// Start heading (ZYX yaw), rad.
    pub yaw_rad: f64,
    /// Start with every rotor at the hover speed (for starts in the air) instead of stopped.
    pub rotors_at_hover: bool,
}

/// A world file (`config/world/*.toml`) as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    /// Airframe file, relative to the config root (the parent of the world file's folder).
    pub airframe: PathBuf,
    /// Control period: one IMU sample and one motor command per period, s.
    pub control_period_s: f64,
    /// RK4 sub-steps per control period.
    pub physics_substeps: u32,
    /// Start state.
    pub initial: InitialConfig,
    /// Home (NED origin) on the Earth.
    pub home: HomeConfig,
    /// Atmosphere (paper Table 3).
    pub atmosphere: AtmosphereConfig,
    /// Wind models and the active one.
    pub wind: WindSection,
    /// Sensors.
    pub sensors: SensorsConfig,
}

/// Everything a [`World`] is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// The truth airframe.
    pub airframe: MamboAirframe,
    /// Sensors.
    pub sensors: SensorsConfig,
    /// The wind model of the run.
    pub wind: WindConfig,
    /// Atmosphere (paper Table 3).
    pub atmosphere: AtmosphereConfig,
    /// Home (NED origin) on the Earth.
    pub home: HomeConfig,
    /// Control period, s (a whole number of µs).
    pub control_period_s: f64,
    /// RK4 sub-steps per control period.
    pub physics_substeps: u32,
    /// Start position, NED, m.
    pub initial_pos_ned_m: [f64; 3],
    /// Start heading, rad.
    pub initial_yaw_rad: f64,
    /// Start with the rotors at the hover speed.
    pub initial_rotors_at_hover: bool,
    /// Run seed: fixes every random draw of the run.
    pub seed: u64,
}

/// The config root of a world file: the parent of its folder (`config/world/x.toml` →
/// `config/`).
pub fn config_root_of(world_file: &Path) -> PathBuf {
    let dir = world_file.parent().unwrap_or(Path::new(""));
    dir.parent().unwrap_or(dir).to_path_buf()
}

/// Control steps per sample of a sensor at `rate_hz` (Hz) with control period `period_s`
/// (s), if that is a whole number ≥ 1.
fn steps_per_sample(rate_hz: f64, period_s: f64) -> Option<u64> {
    let n = 1.0 / (rate_hz * period_s);
    let r = n.round();
    (n.is_finite() && r >= 1.0 && (n - r).abs() < 1e-6 * r.max(1.0)).then_some(r as u64)
}

impl WorldConfig {
    /// Load a world file with the airframe it names, its own wind kind, and `seed`.
    pub fn load(path: &Path, seed: u64) -> Result<Self, WorldError> {
        Self::load_with_wind(path, seed, None)
    }

    /// Load a world file, replacing its wind kind by `wind` when given.
    pub fn load_with_wind(
        path: &Path,
        seed: u64,
        wind: Option<WindKind>,
    ) -> Result<Self, WorldError> {
        let mut file: WorldFile = load_toml(path)?;
        if let Some(kind) = wind {
            file.wind.kind = kind;
        }
        let airframe = MamboAirframe::load(&config_root_of(path).join(&file.airframe))?;
        let v = Validator::new(path);
        file.wind.validate(&v)?;
        let cfg = Self::from_file(&file, airframe, seed);
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// The configuration of a parsed world file with its airframe and a seed.
    pub fn from_file(file: &WorldFile, airframe: MamboAirframe, seed: u64) -> Self {
        Self {
            airframe,
            sensors: file.sensors,
            wind: file.wind.selected(),
            atmosphere: file.atmosphere,
            home: file.home,
            control_period_s: file.control_period_s,
            physics_substeps: file.physics_substeps,
            initial_pos_ned_m: file.initial.pos_ned_m,
            initial_yaw_rad: file.initial.yaw_rad,
            initial_rotors_at_hover: file.initial.rotors_at_hover,
            seed,
        }
    }

    /// The shipped defaults (`config/world/mambo.toml`) around `airframe`, still air.
    pub fn defaults(airframe: MamboAirframe, seed: u64) -> Self {
        Self {
            airframe,
            sensors: SensorsConfig::default(),
            wind: WindConfig::None,
            atmosphere: AtmosphereConfig::default(),
            home: HomeConfig::default(),
            control_period_s: 0.005,
            physics_substeps: 5,
            initial_pos_ned_m: [0.0; 3],
            initial_yaw_rad: 0.0,
            initial_rotors_at_hover: false,
            seed,
        }
    }

    /// Range checks; `origin` names the source in errors, keys are dotted world-file keys.
    pub fn validate(&self, origin: &Path) -> Result<(), ConfigError> {
        let v = Validator::new(origin);
        self.airframe.validate(origin)?;
        v.positive("control_period_s", self.control_period_s)?;
        let us = self.control_period_s * 1e6;
        if !(us >= 1.0 && (us - us.round()).abs() < 1e-6 && us <= 1e6) {
            return Err(v.fail(
                "control_period_s",
                &format!(
                    "must be a whole number of microseconds in [1e-6, 1] s, got {}",
                    self.control_period_s
                ),
            ));
        }
        if !(1..=1000).contains(&self.physics_substeps) {
            return Err(v.fail(
                "physics_substeps",
                &format!("must be in 1..=1000, got {}", self.physics_substeps),
            ));
        }
        for (i, x) in self.initial_pos_ned_m.iter().enumerate() {
            v.finite(&format!("initial.pos_ned_m[{i}]"), *x)?;
        }
        if self.initial_pos_ned_m[2] > 0.0 {
            return Err(v.fail(
                "initial.pos_ned_m[2]",
                "must be <= 0 (the ground is at z = 0, NED z points down)",
            ));
        }
        v.finite("initial.yaw_rad", self.initial_yaw_rad)?;
        self.home.validate(&v)?;
        let a = &self.atmosphere;
        v.positive("atmosphere.temperature_k", a.temperature_k)?;
        v.positive("atmosphere.speed_of_sound_m_s", a.speed_of_sound_m_s)?;
        v.positive("atmosphere.pressure_home_pa", a.pressure_home_pa)?;
        v.positive("atmosphere.density_kg_m3", a.density_kg_m3)?;
        self.wind.validate(&v)?;
        let s = &self.sensors;
        s.imu.validate(&v)?;
        s.mag.validate(&v)?;
        s.baro.validate(&v)?;
        s.sonar.validate(&v)?;
        s.flow.validate(&v)?;
        s.gps.validate(&v)?;
        let control_hz = 1.0 / self.control_period_s;
        for (key, rate) in [
            ("sensors.mag.rate_hz", s.mag.rate_hz),
            ("sensors.baro.rate_hz", s.baro.rate_hz),
            ("sensors.sonar.rate_hz", s.sonar.rate_hz),
            ("sensors.flow.rate_hz", s.flow.rate_hz),
            ("sensors.gps.rate_hz", s.gps.rate_hz),
        ] {
            if steps_per_sample(rate, self.control_period_s).is_none() {
                return Err(v.fail(
                    key,
                    &format!(
                        "must divide the control rate ({control_hz} Hz) a whole number of times, got {rate}"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Ground truth at the sample time, for logs and evaluation (never for the flight stack).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthReading {
    /// Position, NED, m.
    pub pos_ned_m: [f64; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// Attitude quaternion rotating FRD into NED, [w, x, y, z].
    pub att_body_to_ned_wxyz: [f64; 4],
    /// Body rates about FRD x, y, z, rad/s.
    pub rate_frd_rad_s: [f64; 3],
    /// Specific force (what an ideal accelerometer reads), FRD, m/s².
    pub specific_force_frd_m_s2: [f64; 3],
    /// Wind of the last physics sub-step, NED, m/s.
    pub wind_ned_m_s: [f64; 3],
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude, m MSL.
    pub alt_amsl_m: f64,
    /// Resting on the ground.
    pub on_ground: bool,
}

/// Everything the sensors produce at one control step (a sensor not due is `None`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorOutput {
    /// Simulated time of the sample, µs since the start.
    pub time_us: u64,
    /// The IMU sample (every step).
    pub imu: ImuReading,
    /// Magnetic field, FRD, gauss.
    pub mag_frd_gauss: Option<[f64; 3]>,
    /// Barometer.
    pub baro: Option<BaroReading>,
    /// Down-facing sonar.
    pub range: Option<RangeReading>,
    /// Optical flow.
    pub flow: Option<FlowReading>,
    /// GNSS (it describes the vehicle `delay_s` ago).
    pub gps: Option<GpsReading>,
    /// Ground truth.
    pub truth: TruthReading,
}

#[derive(Debug, Clone, Copy)]
struct Schedule {
    mag: u64,
    baro: u64,
    sonar: u64,
    flow: u64,
    gps: u64,
}

/// The world: rigid body, wind, atmosphere and sensors on one simulated clock.
#[derive(Debug, Clone)]
pub struct World {
    config: WorldConfig,
    body: RigidBody,
    wind: Wind,
    imu: Imu,
    mag: Option<Mag>,
    baro: Option<Baro>,
    sonar: Option<Sonar>,
    flow: Option<Flow>,
    gps: Option<Gps>,
    schedule: Schedule,
    period_us: u64,
    substep_s: f64,
    step_index: u64,
    time_us: u64,
    wind_ned_m_s: Vector3<f64>,
    initial: Option<SensorOutput>,
}

/// Normalised motor command (0..1) that holds the airframe's weight: m·g/(4·T_max).
pub fn hover_command(a: &MamboAirframe) -> f64 {
    a.body.mass_kg * a.body.gravity_m_s2 / (4.0 * a.thrust_max_per_rotor_n())
}

impl World {
    /// Build the world of `config` at t = 0.
    pub fn new(config: WorldConfig) -> Result<World, WorldError> {
        config.validate(Path::new("world configuration"))?;
        let a = config.airframe;
        let mut initial = RigidBodyState::at_rest(
            Vector3::from(config.initial_pos_ned_m),
            config.initial_yaw_rad,
        );
        if config.initial_rotors_at_hover {
            let omega = (a.body.mass_kg * a.body.gravity_m_s2
                / (4.0 * a.rotors.thrust_coefficient_n_per_rad2_s2))
                .sqrt();
            initial.rotor_speed_rad_s = [omega; 4];
        }
        let body_scale = BodyScale {
            mass_kg: a.body.mass_kg,
            inertia_kg_m2: [
                a.body.inertia_xx_kg_m2,
                a.body.inertia_yy_kg_m2,
                a.body.inertia_zz_kg_m2,
            ],
        };
        let seed = config.seed;
        let s = config.sensors;
        let p = config.control_period_s;
        let every = |rate: f64| steps_per_sample(rate, p).unwrap_or(1);
        let atmosphere = Atmosphere::new(
            config.atmosphere,
            a.body.gravity_m_s2,
            config.home.alt_amsl_m,
        );
        Ok(World {
            body: RigidBody::new(a, initial),
            wind: Wind::new(&config.wind, seed, body_scale),
            imu: Imu::new(s.imu, seed, p),
            mag: s.mag.enabled.then(|| Mag::new(s.mag, seed)),
            baro: s.baro.enabled.then(|| Baro::new(s.baro, atmosphere, seed)),
            sonar: s.sonar.enabled.then(|| Sonar::new(s.sonar, seed)),
            flow: s.flow.enabled.then(|| Flow::new(s.flow, seed)),
            gps: s.gps.enabled.then(|| Gps::new(s.gps, config.home, seed)),
            schedule: Schedule {
                mag: every(s.mag.rate_hz),
                baro: every(s.baro.rate_hz),
                sonar: every(s.sonar.rate_hz),
                flow: every(s.flow.rate_hz),
                gps: every(s.gps.rate_hz),
            },
            period_us: (p * 1e6).round() as u64,
            substep_s: p / f64::from(config.physics_substeps),
            step_index: 0,
            time_us: 0,
            wind_ned_m_s: Vector3::zeros(),
            initial: None,
            config,
        })
    }

    /// The configuration the world was built from.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// The sensor output at t = 0, before any command (computed once, then repeated).
    pub fn initial_output(&mut self) -> SensorOutput {
        if let Some(out) = self.initial {
            return out;
        }
        let out = self.sample_sensors();
        self.initial = Some(out);
        out
    }

    /// Hold `motor_cmd` (normalised 0..1, Parrot order; clamped, NaN → 0) for one control
    /// period, advance the simulated time by exactly that period, and return the sensors at
    /// the new time.
    pub fn step(&mut self, motor_cmd: [f64; 4]) -> SensorOutput {
        if self.initial.is_none() {
            // The t = 0 sample draws noise: take it first so that every run consumes the
            // random streams alike, whether or not its caller asked for it.
            self.initial_output();
        }
        let t0_s = self.time_us as f64 * 1e-6;
        let h = self.substep_s;
        for i in 0..self.config.physics_substeps {
            let w = self.wind.sample(t0_s + f64::from(i) * h, h);
            self.wind_ned_m_s = w.vel_ned_m_s;
            self.body.step(motor_cmd, &w.disturbance, w.vel_ned_m_s, h);
        }
        self.step_index += 1;
        self.time_us += self.period_us;
        self.sample_sensors()
    }

    /// The rigid body's true state.
    pub fn truth(&self) -> &RigidBodyState {
        self.body.state()
    }

    /// Simulated time, µs since the start.
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// Control steps taken.
    pub fn step_count(&self) -> u64 {
        self.step_index
    }

    /// The control period, µs.
    pub fn control_period_us(&self) -> u64 {
        self.period_us
    }

    /// The hover command of the airframe (normalised 0..1).
    pub fn hover_command(&self) -> f64 {
        hover_command(&self.config.airframe)
    }

    /// The IMU model (to inspect its biases).
    pub fn imu(&self) -> &Imu {
        &self.imu
    }

    fn truth_reading(&self) -> TruthReading {
        let s = self.body.state();
        let q = s.att_body_to_ned.quaternion();
        let g = self.config.home.geodetic(&s.pos_ned_m);
        TruthReading {
            pos_ned_m: s.pos_ned_m.into(),
            vel_ned_m_s: s.vel_ned_m_s.into(),
            att_body_to_ned_wxyz: [q.w, q.i, q.j, q.k],
            rate_frd_rad_s: s.rate_frd_rad_s.into(),
            specific_force_frd_m_s2: self.body.specific_force_frd_m_s2().into(),
            wind_ned_m_s: self.wind_ned_m_s.into(),
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_amsl_m: g.alt_amsl_m,
            on_ground: s.on_ground,
        }
    }

    fn sample_sensors(&mut self) -> SensorOutput {
        let k = self.step_index;
        let snap = TruthSnapshot {
            time_us: self.time_us,
            state: *self.body.state(),
            specific_force_frd_m_s2: self.body.specific_force_frd_m_s2(),
        };
        let sch = self.schedule;
        let imu = self.imu.sample(&snap);
        let mag_frd_gauss = match &mut self.mag {
            Some(m) if k % sch.mag == 0 => Some(m.sample(&snap)),
            _ => None,
        };
        let baro = match &mut self.baro {
            Some(b) if k % sch.baro == 0 => Some(b.sample(&snap)),
            _ => None,
        };
        let range = match &mut self.sonar {
            Some(s) if k % sch.sonar == 0 => Some(s.sample(&snap)),
            _ => None,
        };
        let flow = match &mut self.flow {
            Some(f) if k > 0 => {
                f.integrate(&snap, imu.gyro_frd_rad_s, self.config.control_period_s);
                (k % sch.flow == 0).then(|| f.sample(&snap))
            }
            _ => None,
        };
        let gps = match &mut self.gps {
            Some(g) if k % sch.gps == 0 => Some(g.sample(&snap)),
            Some(g) => {
                g.record(&snap);
                None
            }
            None => None,
        };
        SensorOutput {
            time_us: self.time_us,
            imu,
            mag_frd_gauss,
            baro,
            range,
            flow,
            gps,
            truth: self.truth_reading(),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::environment::wind::ConstantWindConfig;
    use crate::sensors::gps::EARTH_RADIUS_M;

    fn shipped_path() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/world/mambo.toml")
    }

    fn shipped(seed: u64) -> WorldConfig {
        WorldConfig::load(&shipped_path(), seed).expect("config/world/mambo.toml loads")
    }

    /// In the air at 1 m with the rotors at hover speed.
    fn airborne(seed: u64) -> WorldConfig {
        WorldConfig {
            initial_pos_ned_m: [0.0, 0.0, -1.0],
            initial_rotors_at_hover: true,
            ..shipped(seed)
        }
    }

    #[test]
    fn shipped_world_file_loads_with_the_documented_defaults() {
        let cfg = shipped(1);
        let airframe = cfg.airframe;
        assert_eq!(cfg, WorldConfig::defaults(airframe, 1));
    }

    #[test]
    fn same_seed_gives_a_bit_identical_1000_step_stream_and_another_seed_differs() {
        let run = |seed: u64| {
            let mut cfg = airborne(seed);
            cfg.wind = WindConfig::Dryden(crate::environment::wind::DrydenConfig {
                w20_m_s: 3.0,
                altitude_m: 1.0,
                mean_vel_ned_m_s: [0.5, 0.0, 0.0],
                min_advection_speed_m_s: 1.0,
            });
            let mut w = World::new(cfg).unwrap();
            let c = w.hover_command();
            let mut outs = vec![w.initial_output()];
            for k in 0..1000 {
                let wiggle = 0.01 * ((k % 7) as f64 - 3.0) / 3.0;
                outs.push(w.step([c + wiggle, c, c - wiggle, c]));
            }
            format!("{outs:?}")
        };
        let a = run(42);
        assert_eq!(a, run(42));
        assert_ne!(a, run(43));
    }

    #[test]
    fn time_advances_by_exactly_one_control_period_per_step() {
        let mut w = World::new(shipped(1)).unwrap();
        assert_eq!(w.initial_output().time_us, 0);
        for k in 1..=1000u64 {
            assert_eq!(w.step([0.0; 4]).time_us, k * 5000);
        }
        assert_eq!(w.time_us(), 5_000_000);
    }

    #[test]
    fn sensors_arrive_at_their_rates() {
        let mut w = World::new(airborne(1)).unwrap();
        let c = w.hover_command();
        let first = w.initial_output();
        assert!(first.mag_frd_gauss.is_some() && first.baro.is_some());
        assert!(first.range.is_some() && first.gps.is_some() && first.flow.is_none());
        let mut counts = [0usize; 5];
        for _ in 0..200 {
            let o = w.step([c; 4]);
            counts[0] += o.mag_frd_gauss.is_some() as usize;
            counts[1] += o.baro.is_some() as usize;
            counts[2] += o.range.is_some() as usize;
            counts[3] += o.flow.is_some() as usize;
            counts[4] += o.gps.is_some() as usize;
            if let Some(f) = o.flow {
                assert!((f.integration_time_s - 0.04).abs() < 1e-12);
                assert_eq!(f.quality, 255);
            }
        }
        // One simulated second: 100, 50, 20, 25 and 10 samples.
        assert_eq!(counts, [100, 50, 20, 25, 10]);
    }

    #[test]
    fn disabled_sensors_send_nothing() {
        let mut cfg = shipped(1);
        cfg.sensors.mag.enabled = false;
        cfg.sensors.baro.enabled = false;
        cfg.sensors.sonar.enabled = false;
        cfg.sensors.flow.enabled = false;
        cfg.sensors.gps.enabled = false;
        let mut w = World::new(cfg).unwrap();
        for _ in 0..100 {
            let o = w.step([0.0; 4]);
            assert!(o.mag_frd_gauss.is_none() && o.baro.is_none() && o.range.is_none());
            assert!(o.flow.is_none() && o.gps.is_none());
        }
    }

    #[test]
    fn imu_on_the_ground_reads_minus_g_plus_its_bias_through_the_world() {
        let mut w = World::new(shipped(5)).unwrap();
        let n = 2000;
        let mut sum = [0.0; 3];
        let mut bias_sum = [0.0; 3];
        for _ in 0..n {
            let o = w.step([0.0; 4]);
            let b = w.imu().accel_bias_frd_m_s2();
            for i in 0..3 {
                sum[i] += o.imu.accel_frd_m_s2[i];
                bias_sum[i] += b[i];
            }
        }
        let sigma_mean = 6.37e-3 * 200f64.sqrt() / (n as f64).sqrt();
        let expected = [0.0, 0.0, -9.81];
        for i in 0..3 {
            let (mean, bias) = (sum[i] / n as f64, bias_sum[i] / n as f64);
            // Within 4σ of the mean: 4 · 0.090/√2000 = 0.008 m/s².
            assert!(
                (mean - expected[i] - bias).abs() < 4.0 * sigma_mean,
                "axis {i}: mean {mean}, mean bias {bias}"
            );
        }
    }

    #[test]
    fn hover_at_the_hover_command_stays_in_place_without_wind() {
        let mut w = World::new(airborne(1)).unwrap();
        let c = w.hover_command();
        for _ in 0..2000 {
            w.step([c; 4]);
        }
        let s = w.truth();
        let drift = (s.pos_ned_m - Vector3::new(0.0, 0.0, -1.0)).norm();
        assert!(drift < 1e-6, "drift {drift} m after 10 s");
        assert!(!s.on_ground);
    }

    #[test]
    fn hover_drifts_downwind_in_a_constant_wind() {
        let mut cfg = airborne(1);
        cfg.wind = WindConfig::Constant(ConstantWindConfig {
            vel_ned_m_s: [1.0, 0.0, 0.0],
        });
        let mut w = World::new(cfg).unwrap();
        let c = w.hover_command();
        for _ in 0..2000 {
            w.step([c; 4]);
        }
        let s = w.truth();
        // v = 1 − e^(−t c/m), c/m = 0.159 /s: after 10 s, v = 0.796 m/s and x = 5.0 m.
        let k: f64 = 0.01 / 0.063;
        let v = 1.0 - (-10.0 * k).exp();
        let x = 10.0 - v / k;
        assert!((s.vel_ned_m_s.x - v).abs() < 1e-3, "v {}", s.vel_ned_m_s.x);
        assert!((s.pos_ned_m.x - x).abs() < 1e-2, "x {}", s.pos_ned_m.x);
        assert!(s.pos_ned_m.y.abs() < 1e-9 && (s.pos_ned_m.z + 1.0).abs() < 1e-6);
        let out = w.step([c; 4]);
        assert_eq!(out.truth.wind_ned_m_s, [1.0, 0.0, 0.0]);
    }

    #[test]
    fn gps_in_the_world_reports_the_truth_of_100_ms_earlier() {
        let mut cfg = airborne(1);
        cfg.sensors.gps.horizontal_sigma_m = 0.0;
        cfg.sensors.gps.vertical_sigma_m = 0.0;
        cfg.sensors.gps.velocity_sigma_m_s = 0.0;
        cfg.wind = WindConfig::Constant(ConstantWindConfig {
            vel_ned_m_s: [2.0, 0.0, 0.0],
        });
        let mut w = World::new(cfg).unwrap();
        let c = w.hover_command();
        let mut history = vec![w.initial_output().truth];
        let mut checked = 0;
        for k in 1..=400usize {
            let o = w.step([c; 4]);
            history.push(o.truth);
            if let Some(g) = o.gps {
                let then = history[k - 20];
                let north = (g.lat_deg - 47.397742).to_radians() * EARTH_RADIUS_M;
                assert!((north - then.pos_ned_m[0]).abs() < 1e-6, "step {k}");
                assert!((g.vel_ned_m_s[0] - then.vel_ned_m_s[0]).abs() < 1e-12);
                assert!(
                    (north - o.truth.pos_ned_m[0]).abs() > 1e-3,
                    "not delayed at {k}"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 20);
    }

    #[test]
    fn wind_override_picks_that_kind_with_the_file_parameters() {
        let cfg = WorldConfig::load_with_wind(&shipped_path(), 1, Some(WindKind::Gust)).unwrap();
        let WindConfig::Gust(g) = cfg.wind else {
            panic!("not a gust: {:?}", cfg.wind);
        };
        assert_eq!((g.start_s, g.amplitude_m_s), (5.0, [1.0, 0.0, 0.0]));
        let cfg = WorldConfig::load_with_wind(&shipped_path(), 1, Some(WindKind::PaperPulse));
        assert_eq!(cfg.unwrap().wind.kind(), WindKind::PaperPulse);
    }

    #[test]
    fn unknown_and_out_of_range_keys_in_a_world_file_are_named() {
        let root = std::env::temp_dir().join(format!("simulator-world-{}", std::process::id()));
        std::fs::create_dir_all(root.join("world")).unwrap();
        std::fs::create_dir_all(root.join("airframes")).unwrap();
        std::fs::copy(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/airframes/mambo.toml"),
            root.join("airframes/mambo.toml"),
        )
        .unwrap();
        let text = std::fs::read_to_string(shipped_path()).unwrap();
        let cases = [
            ("w20_m_s = 7.72", "w20_m_s = -1.0", "wind.dryden.w20_m_s"),
            ("rate_hz = 25.0", "rate_hz = 30.0", "sensors.flow.rate_hz"),
            (
                "physics_substeps = 5",
                "physics_substeps = 0",
                "physics_substeps",
            ),
            ("satellites = 10", "satellites = 10\nsats = 3", "sats"),
        ];
        for (i, (from, to, key)) in cases.iter().enumerate() {
            let path = root.join(format!("world/case{i}.toml"));
            let edited = text.replace(from, to);
            assert_ne!(edited, text, "{from}");
            std::fs::write(&path, edited).unwrap();
            let e = WorldConfig::load(&path, 1).unwrap_err().to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn a_bad_sensor_rate_is_named() {
        let mut cfg = shipped(1);
        cfg.sensors.flow.rate_hz = 30.0;
        let e = World::new(cfg).unwrap_err().to_string();
        assert!(e.contains("sensors.flow.rate_hz"), "{e}");
    }
}
