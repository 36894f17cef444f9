//! `sitl up --vehicles N`: N independent simulator/autopilot pairs in one command.
//!
//! The numbering follows PX4's multi-vehicle SITL (`px4-rc.mavlink`): vehicle `j` (0-based)
//! is instance `i = base + j`, with system id `1 + i`, simulator TCP `4560 + i`, GCS link on
//! UDP `18570 + i` and API link on UDP `14580 + i` sending to `14540 + i` (MAVSDK) for
//! i < 40; from instance 40 on, where PX4's API layout would cross, the API link binds
//! `16500 + i` and sends to `15500 + i` ([`autopilot::link::gcs::ports`]). Every vehicle's
//! GCS link sends to the same ground-station address (QGroundControl's 14550 by default), as
//! PX4's do: a ground station tells them apart by system id. Up to 254 vehicles from
//! instance 0 (system ids 1..=254); [`check_ports`] refuses a ground-station address that is
//! one of the fleet's own ports.
//!
//! [`plan`] is pure (no sockets, no processes): it checks the request and lists what each
//! vehicle gets. [`Fleet`] starts and stops the pairs.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::Duration;

use autopilot::link::gcs::ports;

use crate::launcher::{self, LaunchError, Sitl, SitlOptions};

/// The largest instance: its system id 1 + i must stay below the ground stations' 255.
pub const MAX_INSTANCE: u16 = ports::MAX_INSTANCE;

/// Why a fleet request was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FleetError {
    /// `--vehicles 0`.
    #[error("--vehicles 0: at least one vehicle is needed")]
    NoVehicles,
    /// The last instance is beyond [`MAX_INSTANCE`].
    #[error(
        "--instance {base} with --vehicles {count} needs instances {base}..={last}, but the last instance is {MAX_INSTANCE} (system id 1 + i at most 254, 255 is the ground stations'): at most {} vehicles from instance {base}",
        (MAX_INSTANCE + 1).saturating_sub(*base)
    )]
    InstanceOverflow {
        /// The first instance.
        base: u16,
        /// How many vehicles.
        count: u16,
        /// The last instance asked for, `base + count - 1`.
        last: u32,
    },
    /// The ground-station address is one of the fleet's own ports.
    #[error(
        "--gcs-remote {remote}: port {port} is vehicle {index}'s {role} (the fleet binds TCP 4560+i, UDP 18570+i, and the API link 14580+i below instance 40, 16500+i from 40)"
    )]
    PortClash {
        /// The ground-station address asked for.
        remote: SocketAddr,
        /// The port both use.
        port: u16,
        /// Which vehicle owns it.
        index: u16,
        /// Which of its ports it is.
        role: &'static str,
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
        // instance <= MAX_INSTANCE (plan): no overflow.
        ports::sim_port(self.instance).unwrap_or(u16::MAX)
    }
    /// GCS link UDP port, 18570 + i.
    pub fn gcs_port(&self) -> u16 {
        ports::gcs_bind_port(self.instance).unwrap_or(u16::MAX)
    }
    /// API link UDP port: 14580 + i below instance 40, 16500 + i from 40 ([`ports`]).
    pub fn api_port(&self) -> u16 {
        ports::api_ports(self.instance).map_or(u16::MAX, |p| p.0)
    }
    /// Where the API link sends (MAVSDK listens there): 14540 + i below instance 40,
    /// 15500 + i from 40.
    pub fn api_remote_port(&self) -> u16 {
        ports::api_ports(self.instance).map_or(u16::MAX, |p| p.1)
    }
}

/// Refuse a ground-station address on this machine that is one of the fleet's own bound
/// ports (a link's bind port, a simulator's TCP port): the GCS links would send into a
/// vehicle's own link. The vehicles' ports are apart by design ([`ports`]), so only
/// `--gcs-remote` can make them meet. Sending to where other links send is by design: all GCS
/// links reach 14550, and PX4's instance 10 sends its API link there too (14540 + 10), so a
/// ground station on 14550 sees system 11 on both of its links.
pub fn check_ports(vehicles: &[Vehicle], gcs_remote: SocketAddr) -> Result<(), FleetError> {
    let ip = gcs_remote.ip();
    if !(ip.is_loopback() || ip.is_unspecified()) {
        return Ok(());
    }
    let port = gcs_remote.port();
    for v in vehicles {
        let roles = [
            (v.gcs_port(), "GCS link bind port"),
            (v.api_port(), "API link bind port"),
            (v.sim_port(), "simulator TCP port"),
        ];
        if let Some(&(_, role)) = roles.iter().find(|(p, _)| *p == port) {
            return Err(FleetError::PortClash {
                remote: gcs_remote,
                port,
                index: v.index,
                role,
            });
        }
    }
    Ok(())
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
            (4602, 18612, 16542, 15542)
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
        assert!(plan(0, 41, 1, None).is_ok());
        assert_eq!(plan(0, 254, 1, None).unwrap()[253].system_id, 254);
        assert_eq!(
            plan(0, 255, 1, None),
            Err(FleetError::InstanceOverflow {
                base: 0,
                count: 255,
                last: 254
            })
        );
        let msg = plan(0, 300, 1, None).unwrap_err().to_string();
        assert!(
            msg.contains("at most 254 vehicles from instance 0"),
            "{msg}"
        );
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
    fn two_hundred_vehicles_have_unique_system_ids_and_ports_and_keep_px4s_below_40() {
        let v = plan(0, 200, 1, None).unwrap();
        let mut ids: Vec<u8> = v.iter().map(|v| v.system_id).collect();
        ids.dedup();
        assert_eq!(ids.len(), 200);
        assert_eq!((v[39].api_port(), v[39].api_remote_port()), (14619, 14579));
        assert_eq!((v[42].api_port(), v[42].api_remote_port()), (16542, 15542));
        assert_eq!((v[199].sim_port(), v[199].gcs_port()), (4759, 18769));
        let mut all: Vec<u16> = v
            .iter()
            .flat_map(|v| {
                [
                    v.gcs_port(),
                    v.api_port(),
                    v.api_remote_port(),
                    v.sim_port(),
                ]
            })
            .collect();
        all.sort_unstable();
        let n = all.len();
        all.dedup();
        assert_eq!(all.len(), n, "a port is used twice");
        let qgc: SocketAddr = "127.0.0.1:14550".parse().unwrap();
        assert!(check_ports(&v, qgc).is_ok());
        // The test suite's ground-station ports 24550 + i are no fleet port either.
        assert!(check_ports(&v, "127.0.0.1:24590".parse().unwrap()).is_ok());
    }

    #[test]
    fn a_ground_station_address_on_a_fleet_port_is_refused_naming_the_vehicle() {
        let v = plan(0, 100, 1, None).unwrap();
        let err = check_ports(&v, "127.0.0.1:18575".parse().unwrap()).unwrap_err();
        assert!(
            matches!(
                err,
                FleetError::PortClash {
                    index: 5,
                    port: 18575,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(
            err.to_string().contains("vehicle 5's GCS link bind port"),
            "{err}"
        );
        let err = check_ports(&v, "127.0.0.1:16560".parse().unwrap()).unwrap_err();
        assert!(
            err.to_string().contains("vehicle 60's API link bind port"),
            "{err}"
        );
        // Where vehicle 60's MAVSDK listens: a ground station may listen there too.
        assert!(check_ports(&v, "127.0.0.1:15560".parse().unwrap()).is_ok());
        // Another machine's port 18575 is not ours.
        assert!(check_ports(&v, "192.0.2.1:18575".parse().unwrap()).is_ok());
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
