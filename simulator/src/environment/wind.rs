//! Wind models: none, constant, Dryden turbulence (MIL-F-8785C, low altitude), the 1−cos
//! discrete gust, and the paper's §4.2 pulse + noise perturbation.
//!
//! The wind is an air velocity in NED (m/s) that enters [`crate::model::rigid_body`]'s
//! linear drag, which acts on the air-relative velocity. The paper's perturbation is not a
//! wind: it enters as a [`Disturbance`] at acceleration level (`spec/control.md` §5).
//!
//! # Dryden (`spec/simulator.md` §5)
//! With h the configured altitude in feet, clamped to [10, 1000] ft (the low-altitude model;
//! 10 ft is the lower bound of its validity, used because a hovering minidrone flies lower):
//! - scale lengths L_w = h, L_u = L_v = h/(0.177 + 0.000823·h)^1.2 (ft, converted to m);
//! - intensities σ_w = 0.1·W20, σ_u = σ_v = σ_w/(0.177 + 0.000823·h)^0.4;
//! - shaping filters H_u = σ_u·√(2L_u/(πV))/(1 + (L_u/V)s) and
//!   H_v,w = σ·√(L/(πV))·(1 + √3(L/V)s)/(1 + (L/V)s)², driven by unit white noise.
//!
//! V, the speed at which the frozen turbulence field is carried past the vehicle, is the
//! horizontal mean wind speed, but at least `min_advection_speed_m_s` (a hovering vehicle
//! in still air would otherwise see V → 0). The filters are discretised exactly at each
//! step length: u is the Gauss–Markov process u ← φu + σ_u·√(1 − φ²)·n with φ = e^(−dt/τ),
//! τ = L/V; v and w are the two-state realisation ẋ1 = (−x1 + σ√τ·n)/τ, ẋ2 = (x1 − x2)/τ,
//! y = √3·x1 + (1 − √3)·x2, advanced with its exact transition matrix and the exact
//! covariance of the integrated noise. Each filter starts from a draw of its stationary
//! distribution, so the σ holds from t = 0. u lies along the horizontal mean wind (north
//! when there is none), v 90° to its right, w down; the turbulence adds to the mean wind.
//!
//! # Discrete gust
//! Per NED axis i, with x = V_adv·(t − t_start) the distance travelled into the gust:
//! 0 for x < 0, A_i/2·(1 − cos(π·x/d_i)) for 0 ≤ x ≤ d_i, A_i beyond (MIL-F-8785C; the
//! MathWorks Discrete Wind Gust block).

use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::Disturbance;
use super::perturbation::{BodyScale, PaperPerturbation, PerturbationConfig};
use crate::rng::GaussianSource;
use config_loader::{ConfigError, Validator};

/// Metres per foot.
const M_PER_FT: f64 = 0.3048;

/// First random stream of the Dryden filters (u, v, w take this and the next two).
pub const DRYDEN_STREAM: u64 = 300;

/// Which wind model is active.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WindKind {
    /// Still air.
    None,
    /// A constant wind.
    Constant,
    /// Dryden turbulence around a mean wind.
    Dryden,
    /// A 1−cos discrete gust.
    Gust,
    /// The paper's §4.2 pulse + noise perturbation (a disturbance, not a wind).
    PaperPulse,
}

/// A constant wind.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstantWindConfig {
    /// Wind velocity (the air's velocity over the ground), NED, m/s.
    pub vel_ned_m_s: [f64; 3],
}

/// Dryden turbulence (MIL-F-8785C low altitude) around a mean wind.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrydenConfig {
    /// Wind speed at 20 ft (6.1 m) that sets the intensities, m/s (light 7.7, moderate 15.4,
    /// severe 23.2).
    pub w20_m_s: f64,
    /// Altitude that sets the scale lengths and intensities, m (clamped to 10–1000 ft).
    pub altitude_m: f64,
    /// Mean wind the turbulence is added to, NED, m/s.
    pub mean_vel_ned_m_s: [f64; 3],
    /// Lowest speed at which the turbulence field passes the vehicle, m/s.
    pub min_advection_speed_m_s: f64,
}

/// A 1−cos discrete gust on each NED axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GustConfig {
    /// Simulated time the gust starts, s.
    pub start_s: f64,
    /// Gust length d per NED axis, m.
    pub length_m: [f64; 3],
    /// Gust amplitude per NED axis, m/s.
    pub amplitude_m_s: [f64; 3],
    /// Speed at which the vehicle travels into the gust, m/s.
    pub advection_speed_m_s: f64,
}

/// The `[wind]` section of a world file: the active kind and the parameters of every kind
/// (so that `--wind` can switch between them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindSection {
    /// The active model.
    pub kind: WindKind,
    /// Parameters of `kind = "constant"`.
    pub constant: ConstantWindConfig,
    /// Parameters of `kind = "dryden"`.
    pub dryden: DrydenConfig,
    /// Parameters of `kind = "gust"`.
    pub gust: GustConfig,
    /// Parameters of `kind = "paper_pulse"`.
    pub paper_pulse: PerturbationConfig,
}

/// The wind model chosen for a run, with its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum WindConfig {
    /// Still air.
    #[default]
    None,
    /// A constant wind.
    Constant(ConstantWindConfig),
    /// Dryden turbulence around a mean wind.
    Dryden(DrydenConfig),
    /// A 1−cos discrete gust.
    Gust(GustConfig),
    /// The paper's §4.2 perturbation, at acceleration level.
    PaperPulse(PerturbationConfig),
}

fn finite3(v: &Validator, key: &str, x: [f64; 3]) -> Result<(), ConfigError> {
    for (i, c) in x.iter().enumerate() {
        v.finite(&format!("{key}[{i}]"), *c)?;
    }
    Ok(())
}

impl WindSection {
    /// The configuration of the active kind.
    pub fn selected(&self) -> WindConfig {
        match self.kind {
            WindKind::None => WindConfig::None,
            WindKind::Constant => WindConfig::Constant(self.constant),
            WindKind::Dryden => WindConfig::Dryden(self.dryden),
            WindKind::Gust => WindConfig::Gust(self.gust),
            WindKind::PaperPulse => WindConfig::PaperPulse(self.paper_pulse),
        }
    }

    /// Range checks of every kind's parameters; keys are named `wind.<kind>.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        WindConfig::Constant(self.constant).validate(v)?;
        WindConfig::Dryden(self.dryden).validate(v)?;
        WindConfig::Gust(self.gust).validate(v)?;
        WindConfig::PaperPulse(self.paper_pulse).validate(v)
    }
}

impl WindConfig {
    /// Range checks; keys are named `wind.<kind>.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        match self {
            WindConfig::None => Ok(()),
            WindConfig::Constant(c) => finite3(v, "wind.constant.vel_ned_m_s", c.vel_ned_m_s),
            WindConfig::Dryden(d) => {
                v.non_negative("wind.dryden.w20_m_s", d.w20_m_s)?;
                v.non_negative("wind.dryden.altitude_m", d.altitude_m)?;
                finite3(v, "wind.dryden.mean_vel_ned_m_s", d.mean_vel_ned_m_s)?;
                v.positive(
                    "wind.dryden.min_advection_speed_m_s",
                    d.min_advection_speed_m_s,
                )
            }
            WindConfig::Gust(g) => {
                v.finite("wind.gust.start_s", g.start_s)?;
                for (i, d) in g.length_m.iter().enumerate() {
                    v.positive(&format!("wind.gust.length_m[{i}]"), *d)?;
                }
                finite3(v, "wind.gust.amplitude_m_s", g.amplitude_m_s)?;
                v.positive("wind.gust.advection_speed_m_s", g.advection_speed_m_s)
            }
            WindConfig::PaperPulse(p) => {
                v.finite("wind.paper_pulse.pulse_amplitude", p.pulse_amplitude)?;
                v.positive("wind.paper_pulse.pulse_period_s", p.pulse_period_s)?;
                v.non_negative("wind.paper_pulse.pulse_width_s", p.pulse_width_s)?;
                v.finite("wind.paper_pulse.pulse_phase_s", p.pulse_phase_s)?;
                v.non_negative("wind.paper_pulse.attitude_noise", p.attitude_noise)?;
                v.non_negative("wind.paper_pulse.noise_hold_s", p.noise_hold_s)
            }
        }
    }

    /// The kind of this configuration.
    pub fn kind(&self) -> WindKind {
        match self {
            WindConfig::None => WindKind::None,
            WindConfig::Constant(_) => WindKind::Constant,
            WindConfig::Dryden(_) => WindKind::Dryden,
            WindConfig::Gust(_) => WindKind::Gust,
            WindConfig::PaperPulse(_) => WindKind::PaperPulse,
        }
    }
}

/// What the environment does to the vehicle over one physics sub-step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WindSample {
    /// Wind velocity, NED, m/s.
    pub vel_ned_m_s: Vector3<f64>,
    /// Disturbance at acceleration level (the paper's perturbation; zero otherwise).
    pub disturbance: Disturbance,
}

/// Dryden scale lengths (m) and intensities (m/s) of u, v, w at `altitude_m` (m) for the
/// wind `w20_m_s` (m/s) at 20 ft: `([L_u, L_v, L_w], [σ_u, σ_v, σ_w])`.
pub fn dryden_scales(altitude_m: f64, w20_m_s: f64) -> ([f64; 3], [f64; 3]) {
    let h_ft = (altitude_m / M_PER_FT).clamp(10.0, 1000.0);
    let base = 0.177 + 0.000823 * h_ft;
    let l_uv_m = h_ft / base.powf(1.2) * M_PER_FT;
    let l_w_m = h_ft * M_PER_FT;
    let sigma_w = 0.1 * w20_m_s;
    let sigma_uv = sigma_w / base.powf(0.4);
    ([l_uv_m, l_uv_m, l_w_m], [sigma_uv, sigma_uv, sigma_w])
}

/// The exactly discretised Dryden u filter (first order).
#[derive(Debug, Clone)]
struct FirstOrder {
    sigma: f64,
    tau_s: f64,
    x: f64,
    phi: f64,
    noise: f64,
    dt_s: f64,
}

impl FirstOrder {
    fn new(sigma: f64, tau_s: f64, rng: &mut GaussianSource) -> Self {
        Self {
            sigma,
            tau_s,
            x: sigma * rng.standard_normal(),
            phi: 1.0,
            noise: 0.0,
            dt_s: 0.0,
        }
    }

    fn advance(&mut self, dt_s: f64, rng: &mut GaussianSource) {
        if dt_s != self.dt_s {
            let e = dt_s / self.tau_s;
            self.phi = (-e).exp();
            self.noise = self.sigma * (-(-2.0 * e).exp_m1()).sqrt();
            self.dt_s = dt_s;
        }
        self.x = self.phi * self.x + self.noise * rng.standard_normal();
    }
}

/// The exactly discretised Dryden v or w filter (two states, repeated pole).
#[derive(Debug, Clone)]
struct SecondOrder {
    sigma: f64,
    tau_s: f64,
    x: Vector2<f64>,
    phi: Matrix2<f64>,
    chol: Matrix2<f64>,
    dt_s: f64,
}

/// Lower Cholesky factor of a symmetric 2×2 covariance (negative pivots rounded to 0).
fn cholesky2(p: &Matrix2<f64>) -> Matrix2<f64> {
    let l11 = p[(0, 0)].max(0.0).sqrt();
    let l21 = if l11 > 0.0 { p[(1, 0)] / l11 } else { 0.0 };
    let l22 = (p[(1, 1)] - l21 * l21).max(0.0).sqrt();
    Matrix2::new(l11, 0.0, l21, l22)
}

/// Output weights of the two-state realisation: y = √3·x1 + (1 − √3)·x2.
fn second_order_output(x: &Vector2<f64>) -> f64 {
    let s3 = 3.0_f64.sqrt();
    s3 * x[0] + (1.0 - s3) * x[1]
}

impl SecondOrder {
    /// Stationary covariance of (x1, x2): σ²·[[1/2, 1/4], [1/4, 1/4]], whatever τ.
    fn stationary(sigma: f64) -> Matrix2<f64> {
        Matrix2::new(0.5, 0.25, 0.25, 0.25) * (sigma * sigma)
    }

    /// Covariance of the noise integrated over a step of ε = dt/τ time constants:
    /// σ²·∫₀^ε e^(−2s)·[[1, s], [s, s²]] ds.
    fn step_covariance(sigma: f64, eps: f64) -> Matrix2<f64> {
        let e2 = (-2.0 * eps).exp();
        let one_minus = -(-2.0 * eps).exp_m1();
        let i0 = 0.5 * one_minus;
        let i1 = 0.25 * (one_minus - e2 * 2.0 * eps);
        let i2 = 0.25 * (one_minus - e2 * (2.0 * eps + 2.0 * eps * eps));
        Matrix2::new(i0, i1, i1, i2) * (sigma * sigma)
    }

    fn new(sigma: f64, tau_s: f64, rng: &mut GaussianSource) -> Self {
        let l = cholesky2(&Self::stationary(sigma));
        let n = Vector2::new(rng.standard_normal(), rng.standard_normal());
        Self {
            sigma,
            tau_s,
            x: l * n,
            phi: Matrix2::identity(),
            chol: Matrix2::zeros(),
            dt_s: 0.0,
        }
    }

    fn advance(&mut self, dt_s: f64, rng: &mut GaussianSource) {
        if dt_s != self.dt_s {
            let eps = dt_s / self.tau_s;
            self.phi = Matrix2::new(1.0, 0.0, eps, 1.0) * (-eps).exp();
            self.chol = cholesky2(&Self::step_covariance(self.sigma, eps));
            self.dt_s = dt_s;
        }
        let n = Vector2::new(rng.standard_normal(), rng.standard_normal());
        self.x = self.phi * self.x + self.chol * n;
    }

    fn output(&self) -> f64 {
        second_order_output(&self.x)
    }
}

/// Dryden turbulence around a mean wind.
#[derive(Debug, Clone)]
pub struct Dryden {
    mean_ned_m_s: Vector3<f64>,
    heading_cos_sin: (f64, f64),
    u: FirstOrder,
    v: SecondOrder,
    w: SecondOrder,
    streams: [GaussianSource; 3],
}

impl Dryden {
    /// Turbulence of `config`, drawn from streams [`DRYDEN_STREAM`]..+2 of `seed`.
    pub fn new(config: &DrydenConfig, seed: u64) -> Self {
        let mean = Vector3::from(config.mean_vel_ned_m_s);
        let horizontal = mean.x.hypot(mean.y);
        let speed = horizontal.max(config.min_advection_speed_m_s);
        let heading_cos_sin = if horizontal > 1e-9 {
            (mean.x / horizontal, mean.y / horizontal)
        } else {
            (1.0, 0.0)
        };
        let (l, sigma) = dryden_scales(config.altitude_m, config.w20_m_s);
        let mut streams = [0, 1, 2].map(|i| GaussianSource::new(seed, DRYDEN_STREAM + i));
        let u = FirstOrder::new(sigma[0], l[0] / speed, &mut streams[0]);
        let v = SecondOrder::new(sigma[1], l[1] / speed, &mut streams[1]);
        let w = SecondOrder::new(sigma[2], l[2] / speed, &mut streams[2]);
        Self {
            mean_ned_m_s: mean,
            heading_cos_sin,
            u,
            v,
            w,
            streams,
        }
    }

    /// The turbulence components (u along the mean wind, v to its right, w down), m/s.
    pub fn components_m_s(&self) -> [f64; 3] {
        [self.u.x, self.v.output(), self.w.output()]
    }

    /// Mean wind plus turbulence, NED, m/s.
    pub fn vel_ned_m_s(&self) -> Vector3<f64> {
        let [u, v, w] = self.components_m_s();
        let (c, s) = self.heading_cos_sin;
        self.mean_ned_m_s + Vector3::new(c * u - s * v, s * u + c * v, w)
    }

    /// Advance the filters by `dt_s` (s).
    pub fn advance(&mut self, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let [su, sv, sw] = &mut self.streams;
        self.u.advance(dt_s, su);
        self.v.advance(dt_s, sv);
        self.w.advance(dt_s, sw);
    }
}

/// The 1−cos discrete gust velocity at `t_s` (s), NED, m/s.
pub fn gust_vel_ned_m_s(g: &GustConfig, t_s: f64) -> Vector3<f64> {
    let x = g.advection_speed_m_s * (t_s - g.start_s);
    Vector3::from_fn(|i, _| {
        let (d, a) = (g.length_m[i], g.amplitude_m_s[i]);
        if x < 0.0 {
            0.0
        } else if x <= d {
            0.5 * a * (1.0 - (std::f64::consts::PI * x / d).cos())
        } else {
            a
        }
    })
}

#[derive(Debug, Clone)]
enum Model {
    None,
    Constant(Vector3<f64>),
    Dryden(Box<Dryden>),
    Gust(GustConfig),
    Paper(Box<PaperPerturbation>),
}

/// The active wind model, stepped in simulated time.
#[derive(Debug, Clone)]
pub struct Wind {
    model: Model,
}

impl Wind {
    /// The model of `config`; `seed` feeds its random streams and `body` turns the paper
    /// perturbation's force/torque units into accelerations.
    pub fn new(config: &WindConfig, seed: u64, body: BodyScale) -> Self {
        let model = match config {
            WindConfig::None => Model::None,
            WindConfig::Constant(c) => Model::Constant(Vector3::from(c.vel_ned_m_s)),
            WindConfig::Dryden(d) => Model::Dryden(Box::new(Dryden::new(d, seed))),
            WindConfig::Gust(g) => Model::Gust(*g),
            WindConfig::PaperPulse(p) => {
                Model::Paper(Box::new(PaperPerturbation::new(*p, seed, body)))
            }
        };
        Self { model }
    }

    /// Wind and disturbance to hold over the physics sub-step [t_s, t_s + dt_s] (s); the
    /// model's state then advances to t_s + dt_s. Call with consecutive sub-steps.
    pub fn sample(&mut self, t_s: f64, dt_s: f64) -> WindSample {
        match &mut self.model {
            Model::None => WindSample::default(),
            Model::Constant(v) => WindSample {
                vel_ned_m_s: *v,
                disturbance: Disturbance::default(),
            },
            Model::Dryden(d) => {
                let vel_ned_m_s = d.vel_ned_m_s();
                d.advance(dt_s);
                WindSample {
                    vel_ned_m_s,
                    disturbance: Disturbance::default(),
                }
            }
            Model::Gust(g) => WindSample {
                vel_ned_m_s: gust_vel_ned_m_s(g, t_s),
                disturbance: Disturbance::default(),
            },
            Model::Paper(p) => WindSample {
                vel_ned_m_s: Vector3::zeros(),
                disturbance: p.at(t_s),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BODY: BodyScale = BodyScale {
        mass_kg: 0.063,
        inertia_kg_m2: [5.82857e-5, 7.16914e-5, 1.0e-4],
    };

    #[test]
    fn dryden_scales_at_ten_feet_in_light_turbulence_match_the_spec() {
        // spec/simulator.md §5: σ_w 0.77, σ_u,v 1.51 m/s, L_w 3.05 m, L_u,v 23 m.
        let (l, s) = dryden_scales(1.0, 7.72);
        assert!((s[2] - 0.772).abs() < 1e-12, "{s:?}");
        assert!((s[0] - 1.515).abs() < 0.005, "{s:?}");
        assert!((l[2] - 3.048).abs() < 1e-12, "{l:?}");
        assert!((l[0] - 23.05).abs() < 0.05, "{l:?}");
    }

    #[test]
    fn second_order_step_keeps_the_stationary_covariance() {
        for eps in [1e-4f64, 1e-2, 0.5, 3.0] {
            let p = SecondOrder::stationary(2.0);
            let phi = Matrix2::new(1.0, 0.0, eps, 1.0) * (-eps).exp();
            let next = phi * p * phi.transpose() + SecondOrder::step_covariance(2.0, eps);
            assert!((next - p).norm() < 1e-12, "eps {eps}: {next:?}");
        }
        // And the output variance of the stationary state is σ².
        let p = SecondOrder::stationary(2.0);
        let s3 = 3.0_f64.sqrt();
        let c = Vector2::new(s3, 1.0 - s3);
        assert!(((c.transpose() * p * c)[0] - 4.0).abs() < 1e-12);
    }

    #[test]
    fn dryden_has_the_intended_sigma_over_a_long_run() {
        let cfg = DrydenConfig {
            w20_m_s: 7.72,
            altitude_m: 3.048,
            mean_vel_ned_m_s: [5.0, 0.0, 0.0],
            min_advection_speed_m_s: 1.0,
        };
        let (_, sigma) = dryden_scales(cfg.altitude_m, cfg.w20_m_s);
        let mut d = Dryden::new(&cfg, 11);
        let n = 400_000;
        let mut sum = [0.0; 3];
        let mut sum_sq = [0.0; 3];
        for _ in 0..n {
            d.advance(0.05);
            let v = d.vel_ned_m_s() - Vector3::from(cfg.mean_vel_ned_m_s);
            for i in 0..3 {
                sum[i] += v[i];
                sum_sq[i] += v[i] * v[i];
            }
        }
        for i in 0..3 {
            let mean = sum[i] / n as f64;
            let sd = (sum_sq[i] / n as f64 - mean * mean).sqrt();
            let ratio = sd / sigma[i];
            eprintln!(
                "Dryden axis {i}: σ {sd:.4} m/s, intended {:.4} (ratio {ratio:.3})",
                sigma[i]
            );
            assert!(
                (ratio - 1.0).abs() < 0.15,
                "axis {i}: σ {sd} vs {}",
                sigma[i]
            );
        }
    }

    #[test]
    fn dryden_turbulence_is_correlated_over_its_time_constant() {
        // u is Gauss–Markov with τ = L_u/V: the lag-τ autocorrelation is e^(−1).
        let cfg = DrydenConfig {
            w20_m_s: 7.72,
            altitude_m: 3.048,
            mean_vel_ned_m_s: [0.0, 0.0, 0.0],
            min_advection_speed_m_s: 5.0,
        };
        let (l, _) = dryden_scales(cfg.altitude_m, cfg.w20_m_s);
        let tau = l[0] / 5.0;
        let dt = 0.05;
        let lag = (tau / dt).round() as usize;
        let mut d = Dryden::new(&cfg, 3);
        let xs: Vec<f64> = (0..300_000)
            .map(|_| {
                d.advance(dt);
                d.components_m_s()[0]
            })
            .collect();
        let var = xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64;
        let cov =
            xs.iter().zip(&xs[lag..]).map(|(a, b)| a * b).sum::<f64>() / (xs.len() - lag) as f64;
        let rho = cov / var;
        assert!((rho - (-1.0f64).exp()).abs() < 0.08, "ρ(τ) = {rho}");
    }

    #[test]
    fn one_minus_cosine_gust_reaches_its_amplitude_and_holds_it() {
        let g = GustConfig {
            start_s: 2.0,
            length_m: [10.0, 10.0, 5.0],
            amplitude_m_s: [1.0, -0.5, 0.4],
            advection_speed_m_s: 5.0,
        };
        assert_eq!(gust_vel_ned_m_s(&g, 1.99), Vector3::zeros());
        let half = gust_vel_ned_m_s(&g, 3.0); // x = 5 m: half of the N/E length, all of D
        assert!((half.x - 0.5).abs() < 1e-12 && (half.y + 0.25).abs() < 1e-12);
        assert!((half.z - 0.4).abs() < 1e-12);
        let full = gust_vel_ned_m_s(&g, 4.0); // x = 10 m
        assert!((full - Vector3::new(1.0, -0.5, 0.4)).norm() < 1e-12);
        assert_eq!(gust_vel_ned_m_s(&g, 100.0), Vector3::new(1.0, -0.5, 0.4));
    }

    #[test]
    fn paper_pulse_is_a_disturbance_not_a_wind() {
        let mut w = Wind::new(
            &WindConfig::PaperPulse(PerturbationConfig::default()),
            1,
            BODY,
        );
        let s = w.sample(0.1, 0.001);
        assert_eq!(s.vel_ned_m_s, Vector3::zeros());
        assert_eq!(s.disturbance.lin_acc_ned_m_s2, [0.025; 3]);
        assert!(s.disturbance.ang_acc_rad_s2[0] != 0.0);
    }

    #[test]
    fn same_seed_same_turbulence_other_seed_other_turbulence() {
        let cfg = WindConfig::Dryden(DrydenConfig {
            w20_m_s: 7.72,
            altitude_m: 1.0,
            mean_vel_ned_m_s: [1.0, 1.0, 0.0],
            min_advection_speed_m_s: 1.0,
        });
        let mut a = Wind::new(&cfg, 4, BODY);
        let mut b = Wind::new(&cfg, 4, BODY);
        let mut c = Wind::new(&cfg, 5, BODY);
        for k in 0..100 {
            let t = k as f64 * 0.001;
            let (x, y, z) = (a.sample(t, 0.001), b.sample(t, 0.001), c.sample(t, 0.001));
            assert_eq!(x, y);
            assert_ne!(x.vel_ned_m_s, z.vel_ned_m_s);
        }
    }
}
