//! The reproduction of the paper's §4.1 and §4.2: each of SMC-STA, SMC-TanH and APID flies
//! the circle without and with the perturbation; Table 2's ISE values are printed beside ours.

use std::path::{Path, PathBuf};

use autopilot::{ControllerConfig, ControllerKind, NominalModel};
use config_loader::ConfigError;
use serde::Serialize;
use simulator::airframe::{MamboAirframe, PaperAirframe};

pub use crate::harness::PlantChoice;
use crate::harness::{self, PlantSpec, RunResult, RunSpec};
use crate::metrics::{AxisValues, Chatter};
use crate::scenarios::Scenario;

/// Table 2 of the paper (ISE), in the order x, y, z, φ, θ, ψ, with the extraction's lost
/// minus signs restored (`spec/control.md` §5).
pub const TABLE2: [(ControllerKind, bool, [f64; 6]); 6] = [
    (
        ControllerKind::Sta,
        false,
        [0.08982, 0.01400, 1.32090, 2.0080e-3, 3.0520e-3, 0.6807e-3],
    ),
    (
        ControllerKind::Tanh,
        false,
        [1.1560, 0.9769, 0.6067, 4.534e-5, 7.990e-5, 8.362e-9],
    ),
    (
        ControllerKind::Apid,
        false,
        [0.596900, 0.008548, 0.953600, 3.635e-7, 4.972e-3, 3.646e-14],
    ),
    (
        ControllerKind::Sta,
        true,
        [
            0.096550, 0.017780, 1.329000, 2.1250e-3, 3.4190e-3, 0.6821e-3,
        ],
    ),
    (
        ControllerKind::Tanh,
        true,
        [2.0950, 1.5850, 0.6069, 0.268e-3, 0.319e-3, 2.385e-7],
    ),
    (
        ControllerKind::Apid,
        true,
        [0.58480, 0.01069, 0.95470, 4.759e-5, 4.950e-3, 5.385e-7],
    ),
];

/// The paper's ISE for one cell of Table 2.
pub fn table2_ise(controller: ControllerKind, perturbed: bool) -> Option<[f64; 6]> {
    TABLE2
        .iter()
        .find(|(c, p, _)| *c == controller && *p == perturbed)
        .map(|(_, _, v)| *v)
}

/// Everything the experiment needs, usually loaded from `config/`.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The scenario (`config/scenarios/paper-circle.toml`).
    pub scenario: Scenario,
    /// The truth.
    pub plant: PlantSpec,
    /// The parameter set of the three laws.
    pub controllers: ControllerConfig,
    /// The autopilot's nominal model.
    pub nominal: NominalModel,
}

/// `name` as a path if it names a file (or looks like one), else `<dir>/<name>.toml`: how
/// scenarios and parameter sets are named on the command line and in campaign files.
pub fn resolve(dir: &Path, name: &str) -> PathBuf {
    let p = PathBuf::from(name);
    if p.is_file() || name.ends_with(".toml") || name.contains('/') {
        p
    } else {
        dir.join(format!("{name}.toml"))
    }
}

impl Experiment {
    /// Load the experiment's files from `config_dir` for `plant`: the scenario file
    /// `scenario`, the parameter set `controllers` (a path, or a name under
    /// `config_dir/controllers/`).
    pub fn load(
        config_dir: &Path,
        plant: PlantChoice,
        scenario: &Path,
        controllers: &Path,
    ) -> Result<Self, ConfigError> {
        let scenario = Scenario::load(scenario)?;
        let controllers = ControllerConfig::load(controllers)?;
        let (plant, nominal_file) = match plant {
            PlantChoice::Paper => (
                PlantSpec::Paper(PaperAirframe::load(
                    &config_dir.join("airframes").join("paper.toml"),
                )?),
                "nominal-paper.toml",
            ),
            PlantChoice::Mambo => (
                PlantSpec::Mambo(MamboAirframe::load(
                    &config_dir.join("airframes").join("mambo.toml"),
                )?),
                "nominal-mambo.toml",
            ),
        };
        let nominal = NominalModel::load(&config_dir.join("autopilot").join(nominal_file))?;
        Ok(Self {
            scenario,
            plant,
            controllers,
            nominal,
        })
    }

    /// The spec of one run of this experiment.
    pub fn run_spec(
        &self,
        controller: ControllerKind,
        perturbed: bool,
        record_trace: bool,
    ) -> RunSpec<'_> {
        RunSpec {
            scenario: &self.scenario,
            plant: self.plant,
            controller,
            controller_config: &self.controllers,
            nominal: self.nominal,
            perturbed,
            record_trace,
        }
    }

    /// Fly the six runs (STA, TanH, APID × without, with perturbation), in parallel on
    /// scoped threads; each run is a pure function of its spec, so the order of completion
    /// does not matter.
    pub fn run_all(&self, record_trace: bool) -> Vec<RunResult> {
        let cells: Vec<(ControllerKind, bool)> = [false, true]
            .iter()
            .flat_map(|&p| ControllerKind::ALL.iter().map(move |&c| (c, p)))
            .collect();
        std::thread::scope(|s| {
            let handles: Vec<_> = cells
                .iter()
                .map(|&(c, p)| {
                    let spec = self.run_spec(c, p, record_trace);
                    s.spawn(move || harness::run(&spec))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    // A run never panics by design; if one did, pass its panic on unchanged.
                    h.join()
                        .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
                })
                .collect()
        })
    }
}

/// One run in the JSON report.
#[derive(Debug, Clone, Serialize)]
pub struct JsonRun {
    /// "apid", "sta" or "tanh".
    pub controller: &'static str,
    /// Whether the perturbation acted.
    pub perturbed: bool,
    /// ISE per axis.
    pub ise: AxisValues,
    /// IAE per axis.
    pub iae: AxisValues,
    /// Total variation of U1..U4.
    pub chatter: Chatter,
    /// Whether the run diverged.
    pub diverged: bool,
}

/// One cell of the paper's Table 2 in the JSON report.
#[derive(Debug, Clone, Serialize)]
pub struct JsonPaperRun {
    /// "apid", "sta" or "tanh".
    pub controller: &'static str,
    /// Whether the perturbation acted.
    pub perturbed: bool,
    /// The paper's ISE per axis.
    pub ise: AxisValues,
}

/// The paper's Table 2 in the JSON report.
#[derive(Debug, Clone, Serialize)]
pub struct JsonPaperTable {
    /// The six cells.
    pub runs: Vec<JsonPaperRun>,
}

/// The whole `sitl paper --json` object.
#[derive(Debug, Clone, Serialize)]
pub struct JsonReport {
    /// Scenario name.
    pub scenario: String,
    /// "paper" or "mambo".
    pub plant: &'static str,
    /// Our six runs.
    pub runs: Vec<JsonRun>,
    /// The paper's values.
    pub paper_table2: JsonPaperTable,
}

/// The JSON report of `runs`.
pub fn json_report(scenario: &str, plant: &PlantSpec, runs: &[RunResult]) -> JsonReport {
    JsonReport {
        scenario: scenario.to_string(),
        plant: plant.name(),
        runs: runs
            .iter()
            .map(|r| JsonRun {
                controller: r.controller.name(),
                perturbed: r.perturbed,
                ise: r.metrics.ise,
                iae: r.metrics.iae,
                chatter: r.metrics.chatter,
                diverged: r.diverged,
            })
            .collect(),
        paper_table2: JsonPaperTable {
            runs: TABLE2
                .iter()
                .map(|(c, p, v)| JsonPaperRun {
                    controller: c.name(),
                    perturbed: *p,
                    ise: AxisValues::from_array(*v),
                })
                .collect(),
        },
    }
}

/// The text table: our ISE beside Table 2 for every cell, then chatter and RMS error.
pub fn format_table(scenario: &str, plant: &PlantSpec, runs: &[RunResult]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let find =
        |c: ControllerKind, p: bool| runs.iter().find(|r| r.controller == c && r.perturbed == p);
    let _ = writeln!(
        out,
        "Scenario {scenario} on the {} plant: ISE, ours | paper Table 2",
        plant.name()
    );
    let _ = write!(out, "{:<8}", "");
    for c in ControllerKind::ALL {
        let _ = write!(out, "{:>29}", c.name().to_uppercase());
    }
    out.push('\n');
    let axes = ["x", "y", "z", "roll", "pitch", "yaw"];
    for p in [false, true] {
        let _ = writeln!(
            out,
            "{}",
            if p {
                "with perturbation"
            } else {
                "without perturbation"
            }
        );
        for (i, axis) in axes.iter().enumerate() {
            let _ = write!(out, "  {axis:<6}");
            for c in ControllerKind::ALL {
                let ours = find(c, p).map_or(f64::NAN, |r| r.metrics.ise.to_array()[i]);
                let paper = table2_ise(c, p).map_or(f64::NAN, |v| v[i]);
                let _ = write!(out, "   {ours:>12.4e} | {paper:>10.3e}");
            }
            out.push('\n');
        }
    }
    let _ = writeln!(
        out,
        "chatter: total variation of U1 [N], U2 [N], U3 [N], U4 [N m]"
    );
    for p in [false, true] {
        for (j, name) in ["u1", "u2", "u3", "u4"].iter().enumerate() {
            let _ = write!(out, "  {name:<3}{:<3}", if p { "(p)" } else { "" });
            for c in ControllerKind::ALL {
                let v = find(c, p).map_or(f64::NAN, |r| {
                    let ch = r.metrics.chatter;
                    [ch.u1, ch.u2, ch.u3, ch.u4][j]
                });
                let _ = write!(out, "{v:>29.4e}");
            }
            out.push('\n');
        }
    }
    let _ = writeln!(
        out,
        "RMS position error after the transient [mm], and divergence"
    );
    for p in [false, true] {
        let _ = write!(out, "  {:<6}", if p { "pert." } else { "clean" });
        for c in ControllerKind::ALL {
            let cell = find(c, p).map_or("-".to_string(), |r| {
                format!(
                    "{:.3}{}",
                    r.metrics.rms_position_error_m * 1e3,
                    if r.diverged { " DIVERGED" } else { "" }
                )
            });
            let _ = write!(out, "{cell:>29}");
        }
        out.push('\n');
    }
    out
}
