//! `sitl up --vehicles N`: N independent simulator/autopilot pairs in one command.
//!
//! The numbering follows PX4's multi-vehicle SITL (`px4-rc.mavlink`): vehicle `j` (0-based)
//! is instance `i = base + j`, with system id `1 + i`, simulator TCP `4560 + i`, GCS link on
//! UDP `18570 + i` and API link on UDP `14580 + i` sending to `14540 + i` (MAVSDK). Every
//! vehicle's GCS link sends to the same ground-station address (QGroundControl's 14550 by
//! default), as PX4's do: a ground station tells them apart by system id.
//!
//! [`plan`] is pure (no sockets, no processes): it checks the request and lists what each
//! vehicle gets. [`Fleet`] starts and stops the pairs.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::Duration;

use crate::launcher::{self, LaunchError, Sitl, SitlOptions};

/// The largest instance: its system id 1 + i must stay below the ground stations' 255.
pub const MAX_INSTANCE: u16 = 253;

/// The most vehicles one command starts. The API link of instance `i` binds 14580 + i and
/// sends to 14540 + i, so instances 40 apart would cross (vehicle j + 40 would send to
/// vehicle j's API port).
pub const MAX_VEHICLES: u16 = 40;

/// Why a fleet request was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FleetError {
    /// `--vehicles 0`.
    #[error("--vehicles 0: at least one vehicle is needed")]
    NoVehicles,
    /// More vehicles than the port layout allows.
    #[error(
        "--vehicles {0}: at most {MAX_VEHICLES} (the API links bind 14580+i and send to 14540+i, so instances {MAX_VEHICLES} apart would cross)"
    )]
    TooManyVehicles(u16),
    /// The last instance is beyond [`MAX_INSTANCE`].
    #[error(
        "--instance {base} with --vehicles {count} needs instances {base}..={last}, but the last instance is {MAX_INSTANCE} (system id 1 + i below 255)"
    )]
    InstanceOverflow {
        /// The first instance.
        base: u16,
        /// How many vehicles.
        count: u16,
        /// The last instance asked for, `base + count - 1`.
        last: u32,
    },
    /// `seed + j` does not fit in 64 bits.
    #[error("--seed {seed} with --vehicles {count}: the last vehicle's seed overflows 64 bits")]
    SeedOverflow {
        /// The first vehicle's seed.
        seed: u64,
        /// How many vehicles.
        count: u16,
    },
}

/// What one vehicle of the fleet gets.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Vehicle {
    /// 0-based position in the fleet.
    pub index: u16,
    /// PX4 instance number, `base + index`.
    pub instance: u16,
    /// MAVLink system id, `1 + instance`.
    pub system_id: u8,
    /// The simulator's seed, `seed + index`.
    pub seed: u64,
    /// The autopilot's parameter file, if one was asked for ([`params_file`]).
    pub params: Option<PathBuf>,
}

impl Vehicle {
    /// Simulator TCP port, 4560 + i.
    pub fn sim_port(&self) -> u16 {
        4560 + self.instance
    }
    /// GCS link UDP port, 18570 + i.
    pub fn gcs_port(&self) -> u16 {
        18570 + self.instance
    }
    /// API link UDP port, 14580 + i.
    pub fn api_port(&self) -> u16 {
        14580 + self.instance
    }
    /// Where the API link sends (MAVSDK listens there), 14540 + i.
    pub fn api_remote_port(&self) -> u16 {
        14540 + self.instance
    }
}

/// The parameter file of instance `instance` in a fleet of `count` from the one given as
/// `--params`: the file itself for a single vehicle, else `<stem>-<instance>.<ext>` in the
/// same folder (`params.toml` → `params-0.toml`, `params-1.toml`, …), so that no two
/// autopilots write one file.
pub fn params_file(given: &Path, instance: u16, count: u16) -> PathBuf {
    if count <= 1 {
        return given.to_path_buf();
    }
    let stem = given
        .file_stem()
        .map_or_else(|| "params".into(), |s| s.to_string_lossy().into_owned());
    let name = match given.extension() {
        Some(ext) => format!("{stem}-{instance}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{instance}"),
    };
    given.with_file_name(name)
}

/// The vehicles of `sitl up --instance base --vehicles count --seed seed [--params p]`, or why
/// the request is refused.
pub fn plan(
    base: u16,
    count: u16,
    seed: u64,
    params: Option<&Path>,
) -> Result<Vec<Vehicle>, FleetError> {
    if count == 0 {
        return Err(FleetError::NoVehicles);
    }
    if count > MAX_VEHICLES {
        return Err(FleetError::TooManyVehicles(count));
    }
    let last = u32::from(base) + u32::from(count) - 1;
    if last > u32::from(MAX_INSTANCE) {
        return Err(FleetError::InstanceOverflow { base, count, last });
    }
    if seed.checked_add(u64::from(count) - 1).is_none() {
        return Err(FleetError::SeedOverflow { seed, count });
    }
    Ok((0..count)
        .map(|index| {
            let instance = base + index;
            Vehicle {
                index,
                instance,
                // instance <= 253 was checked above.
                system_id: u8::try_from(instance + 1).unwrap_or(u8::MAX),
                seed: seed + u64::from(index),
                params: params.map(|p| params_file(p, instance, count)),
            }
        })
        .collect())
}

/// One line per vehicle: its system id, ports and seed.
pub fn describe(v: &Vehicle, gcs_remote: &str) -> String {
    let mut s = format!(
        "vehicle {}: system {}, simulator tcp:127.0.0.1:{} (seed {}), GCS link udp:127.0.0.1:{} -> {}, API link udp:127.0.0.1:{} -> 127.0.0.1:{}",
        v.index,
        v.system_id,
        v.sim_port(),
        v.seed,
        v.gcs_port(),
        gcs_remote,
        v.api_port(),
        v.api_remote_port(),
    );
    if let Some(p) = &v.params {
        s.push_str(&format!(", params {}", p.display()));
    }
    s
}

/// The options of vehicle `v`: `common` with its instance, seed and parameter file; in a
/// fleet the log and data folders get a subfolder per instance (`DIR/<instance>`), so that
/// no two autopilots share one.
pub fn vehicle_options(common: &SitlOptions, v: &Vehicle, count: usize) -> SitlOptions {
    let mut o = common.clone();
    o.instance = v.instance;
    o.seed = v.seed;
    if count > 1 {
        let sub = |d: &Option<PathBuf>| d.as_ref().map(|d| d.join(v.instance.to_string()));
        o.log_dir = sub(&common.log_dir);
        o.data_dir = sub(&common.data_dir);
    }
    if let Some(p) = &v.params {
        o.autopilot_args.push("--params".into());
        o.autopilot_args.push(p.display().to_string());
    }
    o
}

/// How long [`Fleet::poll`] waits for the second process of a pair once the first exited.
pub const PAIR_EXIT_GRACE: Duration = Duration::from_millis(500);

/// How a pair ended, as seen by [`Fleet::poll`].
#[derive(Debug, Clone)]
pub struct PairExit {
    /// Which vehicle.
    pub vehicle: Vehicle,
    /// The autopilot's status, if it had exited.
    pub autopilot: Option<ExitStatus>,
    /// The simulator's status, if it had exited.
    pub simulator: Option<ExitStatus>,
}

impl PairExit {
    /// A normal end: the autopilot exited 0 by itself (e.g. after `--duration`).
    pub fn is_normal(&self) -> bool {
        self.autopilot.is_some_and(|s| s.success())
    }
}

/// Running pairs; dropping it kills them all.
pub struct Fleet {
    pairs: Vec<(Vehicle, Sitl)>,
}

impl Fleet {
    /// Start every vehicle's pair; if one cannot start, the ones already up are stopped.
    pub fn start(common: &SitlOptions, vehicles: &[Vehicle]) -> Result<Self, LaunchError> {
        let mut pairs = Vec::with_capacity(vehicles.len());
        for v in vehicles {
            match Sitl::start(vehicle_options(common, v, vehicles.len())) {
                Ok(s) => pairs.push((v.clone(), s)),
                Err(e) => {
                    let _ = Self { pairs }.stop();
                    return Err(e);
                }
            }
        }
        Ok(Self { pairs })
    }

    /// The first pair (in vehicle order) in which a process has exited, if any. The other
    /// process of that pair is given [`PAIR_EXIT_GRACE`] to exit too (each side ends at once
    /// when the other closes the link), so that the statuses say who ended first: after
    /// `--duration` the autopilot exits 0 and its simulator 3 a moment later.
    pub fn poll(&mut self) -> Result<Option<PairExit>, LaunchError> {
        for (v, s) in &mut self.pairs {
            let (a, sim) = s.wait_both(Duration::ZERO)?;
            if a.is_some() || sim.is_some() {
                let (a, sim) = s.wait_both(PAIR_EXIT_GRACE)?;
                return Ok(Some(PairExit {
                    vehicle: v.clone(),
                    autopilot: a,
                    simulator: sim,
                }));
            }
        }
        Ok(None)
    }

    /// Stop all gracefully: SIGINT to every process at once, then each pair's bounded wait
    /// (3 s, then kill). Returns each vehicle's final statuses.
    pub fn stop(self) -> Result<Vec<PairExit>, LaunchError> {
        for (_, s) in &self.pairs {
            launcher::interrupt(&s.autopilot);
            launcher::interrupt(&s.simulator);
        }
        let mut out = Vec::with_capacity(self.pairs.len());
        for (vehicle, s) in self.pairs {
            let (autopilot, simulator) = s.stop()?;
            out.push(PairExit {
                vehicle,
                autopilot,
                simulator,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn three_vehicles_from_instance_40_get_px4_offsets_consecutive_seeds_and_own_files() {
        let v = plan(40, 3, 7, Some(Path::new("/tmp/x/params.toml"))).unwrap();
        assert_eq!(v.len(), 3);
        let ids: Vec<u8> = v.iter().map(|v| v.system_id).collect();
        assert_eq!(ids, [41, 42, 43]);
        assert_eq!(v[2].instance, 42);
        assert_eq!(
            (
                v[2].sim_port(),
                v[2].gcs_port(),
                v[2].api_port(),
                v[2].api_remote_port()
            ),
            (4602, 18612, 14622, 14582)
        );
        let seeds: Vec<u64> = v.iter().map(|v| v.seed).collect();
        assert_eq!(seeds, [7, 8, 9]);
        assert_eq!(
            v[1].params.as_deref(),
            Some(Path::new("/tmp/x/params-41.toml"))
        );
    }

    #[test]
    fn one_vehicle_keeps_the_given_parameter_file_and_a_file_without_extension_gets_a_suffix() {
        let v = plan(0, 1, 1, Some(Path::new("p.toml"))).unwrap();
        assert_eq!(v[0].params.as_deref(), Some(Path::new("p.toml")));
        assert_eq!(v[0].system_id, 1);
        assert_eq!(
            params_file(Path::new("dir/params"), 5, 2),
            PathBuf::from("dir/params-5")
        );
    }

    #[test]
    fn bad_fleet_requests_are_refused_with_the_reason() {
        assert_eq!(plan(0, 0, 1, None), Err(FleetError::NoVehicles));
        assert_eq!(plan(0, 41, 1, None), Err(FleetError::TooManyVehicles(41)));
        assert!(plan(0, 40, 1, None).is_ok());
        assert_eq!(
            plan(250, 5, 1, None),
            Err(FleetError::InstanceOverflow {
                base: 250,
                count: 5,
                last: 254
            })
        );
        assert_eq!(plan(250, 4, 1, None).unwrap()[3].system_id, 254);
        assert_eq!(
            plan(u16::MAX, 2, 1, None),
            Err(FleetError::InstanceOverflow {
                base: u16::MAX,
                count: 2,
                last: 65536
            })
        );
        assert_eq!(
            plan(0, 2, u64::MAX, None),
            Err(FleetError::SeedOverflow {
                seed: u64::MAX,
                count: 2
            })
        );
        let msg = plan(250, 5, 1, None).unwrap_err().to_string();
        assert!(msg.contains("250..=254"), "{msg}");
    }

    #[cfg(unix)]
    #[test]
    fn a_pair_ended_normally_only_if_its_autopilot_exited_0() {
        use std::os::unix::process::ExitStatusExt;
        let code = |c: i32| Some(ExitStatus::from_raw(c << 8));
        let vehicle = plan(0, 1, 1, None).unwrap().remove(0);
        let exit = |autopilot, simulator| PairExit {
            vehicle: vehicle.clone(),
            autopilot,
            simulator,
        };
        // --duration reached: the autopilot exits 0, its simulator 3 once the link closes.
        assert!(exit(code(0), code(3)).is_normal());
        // The simulator died and the autopilot noticed (3), or had not exited yet.
        assert!(!exit(code(3), Some(ExitStatus::from_raw(9))).is_normal());
        assert!(!exit(None, code(3)).is_normal());
    }

    #[test]
    fn every_vehicles_line_names_its_system_id_and_ports() {
        let v = plan(1, 2, 1, None).unwrap();
        let line = describe(&v[1], "127.0.0.1:14550");
        assert!(line.starts_with("vehicle 1: system 3,"), "{line}");
        for port in ["4562", "18572", "14582", "14542", "14550"] {
            assert!(line.contains(port), "{port} missing: {line}");
        }
    }
}
