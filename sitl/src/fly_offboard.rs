//! `sitl fly offboard`: a scripted Offboard session over MAVLink, as a PX4 SITL user's
//! script flies one. Start both processes, arm, stream SET_POSITION_TARGET_LOCAL_NED, switch
//! to Offboard (DO_SET_MODE 6), then: up to 5 m, a 5 m position square, a 1 m/s velocity
//! leg, SET_ATTITUDE_TARGET steps, a stop; hand back to Hold (DO_SET_MODE 4/3), land, wait
//! for the disarm. Segments are timed on the vehicle's clock (its `time_boot_ms`); the
//! tracking error of each is measured afterwards on the simulator's truth in the autopilot
//! log, beside what was commanded.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    AttitudeTargetTypemask, MavCmd, MavFrame, MavMessage, PositionTargetTypemask,
    SET_ATTITUDE_TARGET_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use serde::Serialize;

use crate::flight_log::{LogError, Table};
use crate::fly::{FlyError, launch_logged};
use crate::fly_mission::{await_first_telemetry, sim_s, trace};
use crate::gcs::{Gcs, land_params};
use crate::launcher::{Sitl, SitlOptions};

/// What one segment commands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Command {
    /// A position (north, east, down from home, m).
    Position {
        /// NED, m.
        ned_m: [f64; 3],
    },
    /// A horizontal velocity (north, east, m/s) at a held height (down, m).
    Velocity {
        /// North, east, m/s.
        ne_m_s: [f64; 2],
        /// NED z held, m.
        down_m: f64,
    },
    /// An attitude (roll, pitch, deg; yaw 0) with the thrust that holds the height.
    Attitude {
        /// Roll, pitch, deg.
        roll_pitch_deg: [f64; 2],
    },
}

/// One segment of the session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Segment {
    /// Its name in the report.
    pub name: &'static str,
    /// The setpoint streamed.
    pub command: Command,
    /// How long, simulated s.
    pub duration_s: f64,
}

/// The session: 5 m up, the square of MAVSDK's offboard_position_ned (5 m sides, 12 s a
/// corner), 1 m/s north for 5 s and a stop, attitude steps of ±8° for 1.5 s, a stop.
pub fn session() -> Vec<Segment> {
    let up = -5.0;
    let pos = |name, n, e, duration_s| Segment {
        name,
        command: Command::Position { ned_m: [n, e, up] },
        duration_s,
    };
    let att = |name, roll, pitch| Segment {
        name,
        command: Command::Attitude {
            roll_pitch_deg: [roll, pitch],
        },
        duration_s: 1.5,
    };
    let vel = |name, n, e, duration_s| Segment {
        name,
        command: Command::Velocity {
            ne_m_s: [n, e],
            down_m: up,
        },
        duration_s,
    };
    vec![
        pos("climb to 5 m", 0.0, 0.0, 15.0),
        pos("corner (5, 0)", 5.0, 0.0, 12.0),
        pos("corner (5, 5)", 5.0, 5.0, 12.0),
        pos("corner (0, 5)", 0.0, 5.0, 12.0),
        pos("corner (0, 0)", 0.0, 0.0, 12.0),
        vel("1 m/s north", 1.0, 0.0, 5.0),
        vel("stop", 0.0, 0.0, 4.0),
        att("roll +8 deg", 8.0, 0.0),
        att("roll -8 deg", -8.0, 0.0),
        att("pitch +8 deg", 0.0, 8.0),
        att("level", 0.0, 0.0),
        vel("hold", 0.0, 0.0, 5.0),
    ]
}

/// The error of one segment, measured on truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "measure", rename_all = "snake_case")]
pub enum Tracking {
    /// Position error over the last 3 s of the segment, m.
    Position {
        /// Largest.
        max_m: f64,
        /// RMS.
        rms_m: f64,
    },
    /// Velocity from 1 s after the start to the end, m/s.
    Velocity {
        /// Mean velocity (north, east).
        mean_ne_m_s: [f64; 2],
        /// Largest deviation from the command.
        max_error_m_s: f64,
    },
    /// Attitude error from 0.5 s after the step to its end, deg.
    Attitude {
        /// Largest of the roll and pitch errors.
        max_deg: f64,
    },
}

/// One segment's line of the report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentReport {
    /// The segment.
    #[serde(flatten)]
    pub segment: Segment,
    /// When it began, simulated s from the Offboard switch.
    pub start_s: f64,
    /// Its error on truth (None if the log held too little of it).
    pub tracking: Option<Tracking>,
}

/// What the session measured.
#[derive(Debug, Clone, Serialize)]
pub struct OffboardReport {
    /// "offboard".
    pub scenario: &'static str,
    /// The segments, in order.
    pub segments: Vec<SegmentReport>,
    /// Offboard was refused before any setpoint (PX4's rule), as it must be.
    pub refused_without_stream: bool,
    /// The vehicle ended on the ground, disarmed.
    pub landed: bool,
    /// Simulated seconds from arming to the disarm.
    pub flight_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Figures written.
    pub figures: Vec<PathBuf>,
}

/// Wall time between two setpoints, ms (at --speed 5, 0.1 s of vehicle time: MAVSDK's
/// examples stream at 10-20 Hz).
const SEND_PERIOD_MS: u64 = 20;

/// Fly the session with the processes of `options` (`default_law` names the law when they
/// do not choose one); `hover_thrust` is the airframe's hover fraction of full thrust; logs
/// and figures go to `out_dir`.
pub fn fly_offboard(
    options: SitlOptions,
    default_law: String,
    hover_thrust: f64,
    out_dir: &Path,
    wall_cap_s: f64,
) -> Result<OffboardReport, FlyError> {
    let law = options.controller.clone();
    let (mut sitl, mut gcs, ap_log, sim_log) = launch_logged(options, out_dir)?;
    let segments = session();
    let flown = drive(&mut sitl, &mut gcs, &segments, hover_thrust, wall_cap_s);
    sitl.stop()?;
    let flown = flown?;
    let segments = analyse(&sim_log, &segments, &flown.starts_s, flown.offboard_at_s)?;
    let mut tr = trace(&ap_log)?;
    tr.controller = law.unwrap_or(default_law);
    let figures =
        crate::report::plots::write_flight_figures(out_dir, &tr, "offboard").map_err(|e| {
            LogError::Io {
                path: out_dir.to_path_buf(),
                source: std::io::Error::other(e.to_string()),
            }
        })?;
    Ok(OffboardReport {
        scenario: "offboard",
        segments,
        refused_without_stream: flown.refused_without_stream,
        landed: flown.landed,
        flight_s: flown.flight_s,
        real_time_factor: flown.real_time_factor,
        figures,
    })
}

struct Flown {
    refused_without_stream: bool,
    /// The Offboard switch, simulated s (vehicle clock).
    offboard_at_s: f64,
    /// Each segment's first setpoint, simulated s.
    starts_s: Vec<f64>,
    landed: bool,
    flight_s: f64,
    real_time_factor: f64,
}

/// The message that streams `c` to the vehicle `target_system` (at its `time_boot_ms`).
fn setpoint(c: &Command, hover_thrust: f64, time_boot_ms: u32, target_system: u8) -> MavMessage {
    // Everything ignored but what `keep` names (the force bit is not an "ignore" bit).
    let ignore_all =
        PositionTargetTypemask::all() - PositionTargetTypemask::POSITION_TARGET_TYPEMASK_FORCE_SET;
    let keep = |bits: PositionTargetTypemask| ignore_all & !bits;
    let base = SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        target_system,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..SET_POSITION_TARGET_LOCAL_NED_DATA::default()
    };
    match *c {
        Command::Position { ned_m } => {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
                x: ned_m[0] as f32,
                y: ned_m[1] as f32,
                z: ned_m[2] as f32,
                type_mask: keep(
                    PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
                        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
                        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE,
                ),
                ..base
            })
        }
        Command::Velocity { ne_m_s, down_m } => {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
                vx: ne_m_s[0] as f32,
                vy: ne_m_s[1] as f32,
                z: down_m as f32,
                type_mask: keep(
                    PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
                        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
                        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE,
                ),
                ..base
            })
        }
        Command::Attitude { roll_pitch_deg } => {
            let (r, p) = (
                roll_pitch_deg[0].to_radians(),
                roll_pitch_deg[1].to_radians(),
            );
            let q = nalgebra::UnitQuaternion::from_euler_angles(r, p, 0.0);
            MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
                time_boot_ms,
                q: [q.w, q.i, q.j, q.k].map(|v| v as f32),
                thrust: (hover_thrust / (r.cos() * p.cos())).min(1.0) as f32,
                target_system,
                target_component: 1,
                type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                    | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                    | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
                ..SET_ATTITUDE_TARGET_DATA::default()
            })
        }
    }
}

/// Stream `c` until the vehicle's clock reaches `until_s`, at most `cap` of wall time.
fn stream(
    gcs: &mut Gcs,
    c: &Command,
    hover_thrust: f64,
    until_s: f64,
    cap: Duration,
) -> Result<(), FlyError> {
    let deadline = Instant::now() + cap;
    // Bounded in count too: one setpoint per period for the whole cap.
    let max_sends = cap.as_millis() as u64 / SEND_PERIOD_MS + 1;
    for _ in 0..max_sends {
        if sim_s(gcs) >= until_s {
            return Ok(());
        }
        if Instant::now() >= deadline {
            break;
        }
        let t = gcs.telemetry();
        let msg = setpoint(
            c,
            hover_thrust,
            t.time_boot_ms.unwrap_or(0),
            t.system_id.unwrap_or(1),
        );
        gcs.send(&msg)?;
        gcs.poll(Duration::from_millis(SEND_PERIOD_MS))?;
    }
    Err(FlyError::Ended(format!(
        "the vehicle's clock did not reach {until_s:.1} s within {:.0} s of wall time",
        cap.as_secs_f64()
    )))
}

fn drive(
    sitl: &mut Sitl,
    gcs: &mut Gcs,
    segments: &[Segment],
    hover_thrust: f64,
    wall_cap_s: f64,
) -> Result<Flown, FlyError> {
    let cap = Duration::from_secs_f64(wall_cap_s);
    await_first_telemetry(sitl, gcs)?;
    gcs.set_rate(30, 50.0)?; // ATTITUDE
    gcs.set_rate(32, 50.0)?; // LOCAL_POSITION_NED: the clock the segments are timed on
    gcs.arm_when_ready(cap)?;
    let wall_start = Instant::now();
    let armed_at = sim_s(gcs);
    // PX4's rule: no Offboard without a setpoint stream.
    let set_offboard = [1.0, 6.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN];
    let refused = gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, set_offboard)?
        == mavlink::dialects::common::MavResult::MAV_RESULT_DENIED;
    // Stream the ground point for 1 s, then switch.
    let ground = Command::Position {
        ned_m: [0.0, 0.0, 0.0],
    };
    stream(gcs, &ground, hover_thrust, sim_s(gcs) + 1.0, cap)?;
    if let Err(e) = gcs.command_accepted(MavCmd::MAV_CMD_DO_SET_MODE, set_offboard) {
        return Err(FlyError::Ended(format!(
            "Offboard refused with a setpoint stream ({e}); the vehicle said {:?}",
            gcs.status_texts()
        )));
    }
    let offboard_at = sim_s(gcs);
    let mut starts = Vec::with_capacity(segments.len());
    let mut end = offboard_at;
    for s in segments {
        starts.push(sim_s(gcs));
        end += s.duration_s;
        stream(gcs, &s.command, hover_thrust, end, cap)?;
    }
    // Hand back to Hold (AUTO.LOITER), then land where it is.
    gcs.command_accepted(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 3.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
    )?;
    gcs.wait_sim_time(((end + 2.0) * 1e3) as u32, cap)?;
    gcs.command_accepted(MavCmd::MAV_CMD_NAV_LAND, land_params())?;
    let t = gcs.wait_until("the landing and the disarm", cap, |t| {
        t.armed == Some(false)
    })?;
    let flight_s = sim_s(gcs) - armed_at;
    let wall = wall_start.elapsed().as_secs_f64();
    if let Some(status) = sitl.autopilot.try_wait().ok().flatten() {
        return Err(FlyError::Ended(format!("autopilot exited early: {status}")));
    }
    Ok(Flown {
        refused_without_stream: refused,
        offboard_at_s: offboard_at,
        starts_s: starts,
        landed: t.armed == Some(false) && t.landed_state == Some(1),
        flight_s,
        real_time_factor: if wall > 0.0 { flight_s / wall } else { 0.0 },
    })
}

/// Each segment's tracking error on the simulator's truth.
fn analyse(
    sim_log: &Path,
    segments: &[Segment],
    starts_s: &[f64],
    offboard_at_s: f64,
) -> Result<Vec<SegmentReport>, LogError> {
    // The simulator's own log: exact truth at every step (the autopilot log's truth columns
    // come through HIL_STATE_QUATERNION's 1e-7° latitude, ~1 cm steps). Positions are about
    // where the vehicle started, the local frame's origin.
    let t = Table::read(sim_log)?;
    let time: Vec<f64> = t
        .integers("time_us")?
        .iter()
        .map(|us| *us as f64 * 1e-6)
        .collect();
    let origin = |v: Vec<f64>| {
        let v0 = v.first().copied().unwrap_or(0.0);
        v.into_iter().map(|x| x - v0).collect::<Vec<f64>>()
    };
    let (n, e, d) = (
        origin(t.numbers("pos_n_m")?),
        origin(t.numbers("pos_e_m")?),
        origin(t.numbers("pos_d_m")?),
    );
    let (vn, ve) = (t.numbers("vel_n_m_s")?, t.numbers("vel_e_m_s")?);
    let (qw, qx, qy, qz) = (
        t.numbers("q_w")?,
        t.numbers("q_x")?,
        t.numbers("q_y")?,
        t.numbers("q_z")?,
    );
    let (roll, pitch): (Vec<f64>, Vec<f64>) = (0..time.len())
        .map(|i| {
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                qw[i], qx[i], qy[i], qz[i],
            ));
            let (r, p, _) = q.euler_angles();
            (r, p)
        })
        .unzip();
    let window = |a: f64, b: f64| -> Vec<usize> {
        (0..time.len())
            .filter(|&i| time[i] >= a && time[i] <= b && n[i].is_finite())
            .collect()
    };
    let mut out = Vec::with_capacity(segments.len());
    for (k, s) in segments.iter().enumerate() {
        let start = starts_s[k];
        let end = starts_s.get(k + 1).copied().unwrap_or(start + s.duration_s);
        let tracking = match s.command {
            Command::Position { ned_m } => {
                let w = window(end - 3.0, end);
                let errs: Vec<f64> = w
                    .iter()
                    .map(|&i| {
                        ((n[i] - ned_m[0]).powi(2)
                            + (e[i] - ned_m[1]).powi(2)
                            + (d[i] - ned_m[2]).powi(2))
                        .sqrt()
                    })
                    .collect();
                (!errs.is_empty()).then(|| Tracking::Position {
                    max_m: errs.iter().copied().fold(0.0, f64::max),
                    rms_m: (errs.iter().map(|x| x * x).sum::<f64>() / errs.len() as f64).sqrt(),
                })
            }
            Command::Velocity { ne_m_s, .. } => {
                let w = window(start + 1.0, end);
                let vels: Vec<[f64; 2]> = w.iter().map(|&i| [vn[i], ve[i]]).collect();
                (!vels.is_empty()).then(|| {
                    let m = vels.len() as f64;
                    Tracking::Velocity {
                        mean_ne_m_s: [
                            vels.iter().map(|v| v[0]).sum::<f64>() / m,
                            vels.iter().map(|v| v[1]).sum::<f64>() / m,
                        ],
                        max_error_m_s: vels
                            .iter()
                            .map(|v| (v[0] - ne_m_s[0]).hypot(v[1] - ne_m_s[1]))
                            .fold(0.0, f64::max),
                    }
                })
            }
            Command::Attitude { roll_pitch_deg } => {
                let w = window(start + 0.5, end);
                (!w.is_empty()).then(|| Tracking::Attitude {
                    max_deg: w
                        .iter()
                        .map(|&i| {
                            (roll[i].to_degrees() - roll_pitch_deg[0])
                                .abs()
                                .max((pitch[i].to_degrees() - roll_pitch_deg[1]).abs())
                        })
                        .fold(0.0, f64::max),
                })
            }
        };
        out.push(SegmentReport {
            segment: *s,
            start_s: start - offboard_at_s,
            tracking,
        });
    }
    Ok(out)
}
