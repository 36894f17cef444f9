//! `sitl fly orbit|square`: the paper's §4.3 flights in SITL. Start both processes, upload
//! the mission over MAVLink, arm, switch to Mission (DO_SET_MODE 4/4, as MAVSDK does), wait
//! on the vehicle's own reports until the mission is complete and the vehicle has landed and
//! disarmed; then read the logs back for IAE per axis (beside the paper's Table 5), the
//! orbit's radius error or the square's corners, and write the figures.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use autopilot::flight::guidance::HomeConfig;
use mavlink::dialects::common::{MavCmd, MavMissionResult};
use serde::Serialize;

use crate::flight_log::{LogError, Table};
use crate::fly::{FlyError, launch_logged};
use crate::gcs::{Gcs, GcsError};
use crate::launcher::{Sitl, SitlOptions};
use crate::metrics::AxisValues;
use crate::missions::{self, Mission};
use crate::trace::{RunTrace, TraceSample};

/// MAVLink's MISSION_STATE_COMPLETE.
const MISSION_STATE_COMPLETE: u8 = 5;

/// IAE per axis (x, y, z in m·s; roll, pitch, yaw in rad·s), as in Table 5.
pub type Iae = AxisValues;

/// What a mission flight measured.
#[derive(Debug, Clone, Serialize)]
pub struct MissionReport {
    /// "orbit" or "square".
    pub scenario: &'static str,
    /// IAE of reference − truth while flying.
    pub iae: Iae,
    /// The paper's row.
    pub paper_table5: Iae,
    /// The vehicle reported MISSION_STATE_COMPLETE.
    pub mission_finished: bool,
    /// The vehicle ended on the ground, disarmed.
    pub landed: bool,
    /// Orbit: RMS of (distance to the centre − 0.5 m) once on the circle, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius_error_rms_m: Option<f64>,
    /// Square: closest approach to each corner, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corner_distances_m: Option<Vec<f64>>,
    /// Simulated seconds from arming to the disarm.
    pub flight_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Figures written.
    pub figures: Vec<PathBuf>,
}

/// Fly `s` with the processes of `options`; logs and figures go to `out_dir`.
pub fn fly_mission(
    s: Mission,
    options: SitlOptions,
    home: &HomeConfig,
    out_dir: &Path,
    wall_cap_s: f64,
) -> Result<MissionReport, FlyError> {
    let (mut sitl, mut gcs, ap_log, sim_log) = launch_logged(options, out_dir)?;
    let flown = drive(s, &mut sitl, &mut gcs, home, wall_cap_s);
    sitl.stop()?;
    let (finished, landed, flight_s, rtf) = flown?;
    let mut report = analyse(s, &ap_log, &sim_log)?;
    report.mission_finished = finished;
    report.landed = landed;
    report.flight_s = flight_s;
    report.real_time_factor = rtf;
    report.figures = write_plots(s, &ap_log, out_dir)?;
    Ok(report)
}

fn drive(
    s: Mission,
    sitl: &mut Sitl,
    gcs: &mut Gcs,
    home: &HomeConfig,
    wall_cap_s: f64,
) -> Result<(bool, bool, f64, f64), FlyError> {
    let cap = Duration::from_secs_f64(wall_cap_s);
    await_first_telemetry(sitl, gcs)?;
    gcs.set_rate(30, 50.0)?;
    let items = missions::mission(s, home);
    match gcs.upload_mission(&items, cap)? {
        MavMissionResult::MAV_MISSION_ACCEPTED => {}
        other => {
            return Err(FlyError::Ended(format!(
                "mission upload refused: {other:?}"
            )));
        }
    }
    gcs.arm_when_ready(cap)?;
    let wall_start = Instant::now();
    let sim_start = sim_s(gcs);
    // DO_SET_MODE: custom mode, AUTO (4), MISSION (4) — what MAVSDK's start_mission sends.
    gcs.command_accepted(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 4.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
    )?;
    let t = gcs.wait_until("the end of the mission and the disarm", cap, |t| {
        t.armed == Some(false) && t.mission.is_some_and(|m| m.2 == MISSION_STATE_COMPLETE)
    })?;
    let flight_s = sim_s(gcs) - sim_start;
    let wall = wall_start.elapsed().as_secs_f64();
    if let Some(status) = sitl.autopilot.try_wait().ok().flatten() {
        return Err(FlyError::Ended(format!("autopilot exited early: {status}")));
    }
    let finished = t.mission.is_some_and(|m| m.2 == MISSION_STATE_COMPLETE);
    let landed = t.armed == Some(false) && t.landed_state == Some(1);
    Ok((
        finished,
        landed,
        flight_s,
        if wall > 0.0 { flight_s / wall } else { 0.0 },
    ))
}

/// Say hello and wait for the first telemetry; a process that exits meanwhile (a bad flag
/// or config) ends the wait.
pub(crate) fn await_first_telemetry(sitl: &mut Sitl, gcs: &mut Gcs) -> Result<(), FlyError> {
    gcs.heartbeat()?;
    let started = Instant::now();
    loop {
        let seen = gcs.wait_until("first telemetry", Duration::from_millis(500), |t| {
            t.time_boot_ms.is_some_and(|ms| ms >= 500) && t.system_id.is_some()
        });
        match seen {
            Ok(_) => break,
            Err(GcsError::Timeout { .. }) if started.elapsed() < Duration::from_secs(30) => {
                // Its last words name the reason, e.g. the address a link could not bind.
                if let Some(report) = sitl.ended()? {
                    return Err(FlyError::Ended(format!(
                        "before the first telemetry: {report}"
                    )));
                }
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

pub(crate) fn sim_s(gcs: &Gcs) -> f64 {
    f64::from(gcs.telemetry().time_boot_ms.unwrap_or(0)) * 1e-3
}

/// The flying part of the autopilot log as a trace: truth (from the simulator, relative to
/// the start) against the references.
pub(crate) fn trace(ap_log: &Path) -> Result<RunTrace, LogError> {
    let t = Table::read(ap_log)?;
    let col = |n: &str| t.numbers(n);
    let time = t.integers("time_us")?;
    let (rn, re, rd) = (col("ref_n_m")?, col("ref_e_m")?, col("ref_d_m")?);
    let (tn, te, td) = (col("truth_n_m")?, col("truth_e_m")?, col("truth_d_m")?);
    let (tr, tp, ty) = (
        col("truth_roll_rad")?,
        col("truth_pitch_rad")?,
        col("truth_yaw_rad")?,
    );
    let (ar, ap, ay) = (
        col("ref_roll_rad")?,
        col("ref_pitch_rad")?,
        col("ref_yaw_rad")?,
    );
    let u = [col("u1_n")?, col("u2_n")?, col("u3_n")?, col("u4_n_m")?];
    let mut samples = Vec::with_capacity(time.len());
    for i in 0..time.len() {
        if !(rn[i].is_finite() && tn[i].is_finite() && ar[i].is_finite()) {
            continue;
        }
        samples.push(TraceSample {
            t_s: time[i] as f64 * 1e-6,
            pos_ned_m: [tn[i], te[i], td[i]],
            pos_ref_ned_m: [rn[i], re[i], rd[i]],
            att_rad: [tr[i], tp[i], ty[i]],
            att_ref_rad: [ar[i], ap[i], ay[i]],
            u: [u[0][i], u[1][i], u[2][i], u[3][i]],
        });
    }
    Ok(RunTrace {
        controller: "apid".into(),
        perturbed: false,
        samples,
    })
}

fn analyse(s: Mission, ap_log: &Path, sim_log: &Path) -> Result<MissionReport, LogError> {
    let tr = trace(ap_log)?;
    let (iae, _) = tracking_integrals(&tr.samples);
    // Truth from the simulator's own log (exact, every step).
    let sim = Table::read(sim_log)?;
    let n = sim.numbers("pos_n_m")?;
    let e = sim.numbers("pos_e_m")?;
    let (n0, e0) = (
        n.first().copied().unwrap_or(0.0),
        e.first().copied().unwrap_or(0.0),
    );
    let pts: Vec<[f64; 2]> = n.iter().zip(&e).map(|(a, b)| [a - n0, b - e0]).collect();
    let phases = Table::read(ap_log)?.text("mode")?;
    let mut radius = None;
    let mut corners = None;
    match s {
        Mission::Orbit => {
            // Once on the circle: from the first sample within 5 cm of it while the
            // vehicle orbits (Mission mode, above 0.5 m), to the start of the landing.
            let ap = Table::read(ap_log)?;
            let tn = ap.numbers("truth_n_m")?;
            let te = ap.numbers("truth_e_m")?;
            let td = ap.numbers("truth_d_m")?;
            let phase = ap.text("phase")?;
            radius = orbit_radius_rms(
                (0..tn.len())
                    .filter(|&i| phase[i] == "Track" && phases[i] == "Mission")
                    .map(|i| [tn[i], te[i], td[i]]),
            );
        }
        Mission::Square => corners = Some(corner_distances(&pts)),
    }
    Ok(MissionReport {
        scenario: s.name(),
        iae,
        paper_table5: Iae::from_array(s.paper_table5()),
        mission_finished: false,
        landed: false,
        radius_error_rms_m: radius,
        corner_distances_m: corners,
        flight_s: 0.0,
        real_time_factor: 0.0,
        figures: Vec::new(),
    })
}

/// ∫|e| dt and ∫e² dt per axis (x, y, z, roll, pitch, yaw; yaw wrapped) of reference −
/// truth over `samples` (in time order), skipping gaps of 0.1 s or more. The IAE of
/// `sitl fly orbit|square` and of the full-stack campaigns (`sitl campaign --stack full`).
pub fn tracking_integrals(samples: &[TraceSample]) -> (Iae, Iae) {
    let mut iae = [0.0; 6];
    let mut ise = [0.0; 6];
    for w in samples.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let dt = b.t_s - a.t_s;
        if !(dt > 0.0 && dt < 0.1) {
            continue;
        }
        for i in 0..6 {
            let e = if i < 3 {
                a.pos_ref_ned_m[i] - a.pos_ned_m[i]
            } else if i == 5 {
                autopilot::flight::control::wrap_pi(a.att_ref_rad[2] - a.att_rad[2])
            } else {
                a.att_ref_rad[i - 3] - a.att_rad[i - 3]
            };
            iae[i] += e.abs() * dt;
            ise[i] += e * e * dt;
        }
    }
    (Iae::from_array(iae), Iae::from_array(ise))
}

/// The orbit's radius error: RMS of (distance to [`missions::ORBIT_CENTER_NE_M`] −
/// [`missions::ORBIT_RADIUS_M`]) over the truth positions (NED from home, m, in time order)
/// taken while the vehicle orbits (Track phase, Mission mode), above 0.5 m, from the first
/// one within 5 cm of the circle on. None when it never got there.
pub fn orbit_radius_rms(orbiting_pos_ned_m: impl IntoIterator<Item = [f64; 3]>) -> Option<f64> {
    let [cn, ce] = missions::ORBIT_CENTER_NE_M;
    let errs: Vec<f64> = orbiting_pos_ned_m
        .into_iter()
        .filter(|p| p[2] < -0.5)
        .map(|p| (p[0] - cn).hypot(p[1] - ce) - missions::ORBIT_RADIUS_M)
        .skip_while(|d| d.abs() > 0.05)
        .collect();
    (!errs.is_empty()).then(|| (errs.iter().map(|d| d * d).sum::<f64>() / errs.len() as f64).sqrt())
}

/// Closest approach to each corner of the square after the previous corner's (so the last
/// corner, home, is not counted as reached at the start).
pub fn corner_distances(pts: &[[f64; 2]]) -> Vec<f64> {
    let mut from = 0;
    let mut out = Vec::new();
    for c in &missions::square_corners_ne()[1..] {
        let (best_i, best) = pts
            .iter()
            .enumerate()
            .skip(from)
            .map(|(i, p)| (i, (p[0] - c[0]).hypot(p[1] - c[1])))
            .fold((from, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        out.push(best);
        from = best_i;
    }
    out
}

fn write_plots(s: Mission, ap_log: &Path, dir: &Path) -> Result<Vec<PathBuf>, LogError> {
    let tr = trace(ap_log)?;
    let io = |e: crate::report::ReportError| LogError::Io {
        path: dir.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    };
    // Our Figures 8–11: 8/9 the orbit's path and states, 10/11 the square's.
    let path_figure = match s {
        Mission::Orbit => 8,
        Mission::Square => 10,
    };
    crate::report::plots::write_mission_figures(dir, &tr, s.name(), path_figure).map_err(io)
}
