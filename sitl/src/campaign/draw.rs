//! The perturbation draws of a campaign: each a pure function of (campaign seed, draw index,
//! ranges), so any flight of a campaign can be flown again on its own, on any machine.

use serde::{Deserialize, Serialize};
use simulator::rng::GaussianSource;

/// Which wind a draw flies in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum WindChoice {
    /// Still air.
    None,
    /// Dryden turbulence (the world file's `[wind.dryden]`).
    Dryden,
    /// A 1−cos gust (the world file's `[wind.gust]`) at a drawn start time and heading.
    Gust,
}

impl WindChoice {
    /// Every choice.
    pub const ALL: [WindChoice; 3] = [WindChoice::None, WindChoice::Dryden, WindChoice::Gust];

    /// "none", "dryden" or "gust".
    pub fn name(self) -> &'static str {
        match self {
            WindChoice::None => "none",
            WindChoice::Dryden => "dryden",
            WindChoice::Gust => "gust",
        }
    }
}

impl std::str::FromStr for WindChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|w| w.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("unknown wind `{s}`: expected none, dryden or gust"))
    }
}

/// The ranges the draws come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrawRanges {
    /// Mass and inertia error levels p (fractions: 0.5 = ±50 %). Draw d uses level
    /// `levels[d % len]`, and each of the mass and the three inertias is scaled by an
    /// independent uniform draw in [1 − p, 1 + p] (at least [`MIN_SCALE`]).
    pub mass_inertia_levels: Vec<f64>,
    /// Motor gain spread s: each motor's gain is uniform in [1 − s, 1 + s].
    pub motor_spread: f64,
    /// The winds drawn from (uniformly).
    pub winds: Vec<WindChoice>,
    /// The estimate-error levels drawn from (uniformly); 0 = the truth.
    pub noise_levels: Vec<f64>,
}

/// The smallest mass or inertia scale drawn: a body with no mass is not a vehicle [E].
pub const MIN_SCALE: f64 = 0.05;

/// One perturbation draw: what the truth is in this flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Draw {
    /// The draw's index in the campaign.
    pub index: usize,
    /// Its mass and inertia error level p (fraction).
    pub mass_inertia_level: f64,
    /// True mass over nominal.
    pub mass_scale: f64,
    /// True Ixx, Iyy, Izz over nominal.
    pub inertia_scale: [f64; 3],
    /// Per-motor gain, Parrot rotor order.
    pub motor_gain: [f64; 4],
    /// The wind.
    pub wind: WindChoice,
    /// The gust's start, s, and heading of its horizontal amplitude, rad (gust only).
    pub gust_start_s: f64,
    /// Heading the gust blows towards, rad from north.
    pub gust_heading_rad: f64,
    /// The estimate-error level.
    pub noise_level: f64,
    /// The seed of the flight's own random streams (wind, estimate errors, §4.2 noise).
    pub flight_seed: u64,
}

impl Draw {
    /// Scale a nominal mass (kg) and inertias Ixx, Iyy, Izz (kg·m²) to this draw's truth.
    pub fn scale_body(&self, mass_kg: &mut f64, inertia_kg_m2: [&mut f64; 3]) {
        *mass_kg *= self.mass_scale;
        for (i, s) in inertia_kg_m2.into_iter().zip(self.inertia_scale) {
            *i *= s;
        }
    }
}

/// Draw `index` of the campaign seeded `seed`.
pub fn draw(seed: u64, index: usize, r: &DrawRanges) -> Draw {
    // One stream per draw, far from the streams a flight itself uses.
    let mut g = GaussianSource::new(seed, 0xD7A0_0000_0000 + index as u64);
    let level = if r.mass_inertia_levels.is_empty() {
        0.0
    } else {
        r.mass_inertia_levels[index % r.mass_inertia_levels.len()]
    };
    let mut uniform = |half_width: f64| 1.0 + half_width * (2.0 * g.uniform_open01() - 1.0);
    let mass_scale = uniform(level).max(MIN_SCALE);
    let inertia_scale = [
        uniform(level).max(MIN_SCALE),
        uniform(level).max(MIN_SCALE),
        uniform(level).max(MIN_SCALE),
    ];
    let motor_gain = [
        uniform(r.motor_spread),
        uniform(r.motor_spread),
        uniform(r.motor_spread),
        uniform(r.motor_spread),
    ];
    let pick = |g: &mut GaussianSource, n: usize| {
        ((g.uniform_open01() * n as f64) as usize).min(n.saturating_sub(1))
    };
    let wind = if r.winds.is_empty() {
        WindChoice::None
    } else {
        r.winds[pick(&mut g, r.winds.len())]
    };
    let noise_level = if r.noise_levels.is_empty() {
        0.0
    } else {
        r.noise_levels[pick(&mut g, r.noise_levels.len())]
    };
    let gust_start_s = 5.0 + 30.0 * g.uniform_open01();
    let gust_heading_rad = std::f64::consts::TAU * g.uniform_open01();
    // 53 random bits.
    let flight_seed = (g.uniform_open01() * 9_007_199_254_740_992.0) as u64;
    Draw {
        index,
        mass_inertia_level: level,
        mass_scale,
        inertia_scale,
        motor_gain,
        wind,
        gust_start_s,
        gust_heading_rad,
        noise_level,
        flight_seed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ranges() -> DrawRanges {
        DrawRanges {
            mass_inertia_levels: vec![0.5, 1.0],
            motor_spread: 0.1,
            winds: WindChoice::ALL.to_vec(),
            noise_levels: vec![0.0, 1.0, 2.0],
        }
    }

    #[test]
    fn a_draw_is_a_pure_function_of_seed_and_index() {
        let r = ranges();
        assert_eq!(draw(7, 12, &r), draw(7, 12, &r));
        assert_ne!(draw(7, 12, &r), draw(7, 13, &r));
        assert_ne!(draw(7, 12, &r), draw(8, 12, &r));
    }

    #[test]
    fn draws_stay_within_their_ranges_and_cycle_the_levels() {
        let r = ranges();
        let mut winds = std::collections::BTreeSet::new();
        for i in 0..400 {
            let d = draw(3, i, &r);
            let p = [0.5, 1.0][i % 2];
            assert_eq!(d.mass_inertia_level, p);
            for s in std::iter::once(d.mass_scale).chain(d.inertia_scale) {
                assert!(s >= (1.0 - p).max(MIN_SCALE) && s <= 1.0 + p, "{s} at ±{p}");
            }
            assert!(d.motor_gain.iter().all(|g| (0.9..=1.1).contains(g)));
            assert!([0.0, 1.0, 2.0].contains(&d.noise_level));
            winds.insert(d.wind);
        }
        assert_eq!(winds.len(), 3, "every wind is drawn");
    }
}
