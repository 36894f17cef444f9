//! Flags shared by several subcommands: the two-process pair's (`up`, `fly`) and the
//! scenario overrides (`paper`, `run`).

use std::path::Path;

use anyhow::{Result, bail};
use autopilot::ControllerKind;
use clap::ValueEnum;
use simulator::environment::perturbation::NoiseSpread;
use sitl::launcher::{self, SitlOptions, Speed};
use sitl::scenarios::{InitialStateSpec, Scenario};

use super::UsageError;

/// Flags shared by the two-process commands.
#[derive(clap::Args, Debug, Clone)]
pub struct PairArgs {
    /// Instance number (TCP 4560+i, UDP 18570+i); default: 0 for `up`, a free one otherwise.
    #[arg(long)]
    instance: Option<u16>,
    /// Simulator pacing: 1 = real time, N = N times faster, max = as fast as possible
    /// (default: 1 for `up`, 20 for `fly hover`, max for the other flights).
    #[arg(long)]
    speed: Option<String>,
    /// Seed of every random draw of the simulator.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Control law: apid, sta or tanh (default: the autopilot config's).
    #[arg(long)]
    controller: Option<ControllerKind>,
}

impl PairArgs {
    /// The launcher's options for the configuration folder `cfg`, with the defaults of the
    /// calling command.
    pub fn options(
        &self,
        cfg: &Path,
        default_instance: Option<u16>,
        default_speed: &str,
    ) -> Result<SitlOptions> {
        let mut o = SitlOptions::new(&std::path::absolute(cfg).unwrap_or(cfg.to_path_buf()));
        o.instance = match (self.instance, default_instance) {
            (Some(i), _) | (None, Some(i)) => i,
            (None, None) => launcher::free_instance()?,
        };
        o.speed = parse_speed(self.speed.as_deref().unwrap_or(default_speed))?;
        o.seed = self.seed;
        o.controller = self.controller.map(|c| c.name().to_string());
        Ok(o)
    }
}

/// `--speed`: a positive factor or `max`.
fn parse_speed(s: &str) -> Result<Speed> {
    if s == "max" {
        return Ok(Speed::Max);
    }
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 => Ok(Speed::Factor(f)),
        _ => bail!(UsageError(format!(
            "--speed `{s}`: expected a positive number or `max`"
        ))),
    }
}

/// Command-line overrides of a scenario's engineering choices (`spec/control.md` §5).
#[derive(clap::Args, Debug, Clone)]
pub struct Overrides {
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Hold time of each attitude-noise sample, s (the spec's default is 0.1).
    #[arg(long)]
    noise_hold: Option<f64>,
    /// Read the 0.08 of N(0, 0.08) as a variance or as a standard deviation.
    #[arg(long, value_enum)]
    noise_spread: Option<SpreadArg>,
    /// Initial state: on the ground below the reference's start, or the paper's literal one.
    #[arg(long, value_enum)]
    initial_state: Option<InitialArg>,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum SpreadArg {
    /// 0.08 is the variance (sigma 0.283).
    Variance,
    /// 0.08 is the standard deviation.
    Sigma,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum InitialArg {
    /// (0, 1, 0) for the circle: on the ground below the reference at t = 0.
    BelowReferenceStart,
    /// The paper's literal (x, y, z, roll, pitch, yaw) = (0, 0, 0, 0, 0, 1).
    Literal,
}

impl Overrides {
    /// Apply to `scenario`, rejecting values out of range.
    pub fn apply(&self, scenario: &mut Scenario) -> Result<()> {
        if let Some(s) = self.seed {
            scenario.seed = s;
        }
        if let Some(h) = self.noise_hold {
            if !(h.is_finite() && h > 0.0) {
                bail!(UsageError(format!(
                    "--noise-hold must be a positive number of seconds, got {h}"
                )));
            }
            scenario.perturbation.noise_hold_s = h;
        }
        if let Some(sp) = self.noise_spread {
            scenario.perturbation.noise_spread = match sp {
                SpreadArg::Variance => NoiseSpread::Variance,
                SpreadArg::Sigma => NoiseSpread::Sigma,
            };
        }
        if let Some(i) = self.initial_state {
            scenario.initial_state = match i {
                InitialArg::BelowReferenceStart => InitialStateSpec::BelowReferenceStart,
                InitialArg::Literal => InitialStateSpec::Literal,
            };
        }
        Ok(())
    }
}
