//! The library behind `sitl`, the front door of the Mambo SITL: in-process closed-loop runs,
//! the paper's experiments, metrics, reports, campaigns and tuning. Its subcommands:
//!
//! - `sitl paper`: the §4.1/4.2 circle experiment ([`paper`], [`report`]).
//! - `sitl run`: a scenario file flown with one law or all ([`harness`], [`scenarios`]).
//! - `sitl up`: the simulator and the autopilot until Ctrl-C ([`launcher`], [`multi`]).
//! - `sitl fly`: the hover ([`fly`]), orbit or square ([`fly_mission`], [`missions`]) over MAVLink.
//! - `sitl bench`: step, flight and peer timings ([`bench`](mod@bench), [`bench_report`]).
//! - `sitl campaign`: robustness campaigns over drawn errors, sharded or whole ([`campaign`]).
//! - `sitl tune`: the APID gains tuned against a campaign, written as parameter files ([`tune`]).
//!
//! # Layout
//! - [`harness`]: a plant and a controller on one simulated clock (no sockets, no threads).
//! - [`scenarios`]: the paper's scenarios as data (`config/scenarios/*.toml`).
//! - [`metrics`]: ISE, IAE, chatter, RMS position error.
//! - [`paper`]: the §4.1/4.2 reproduction (3 laws × with/without perturbation) and Table 2;
//!   the plant choice.
//! - [`report`]: text table, JSON, CSV traces and SVG figures.
//! - [`trace`]: the recorded time series.
//! - [`paths`]: where the shipped configuration files are found.
//! - [`launcher`]: start and stop the two SITL processes (simulator + autopilot).
//! - [`gcs`]: a small MAVLink ground station for `sitl fly` and the end-to-end tests.
//! - [`fly`]: the hover flight over MAVLink; [`flight_log`]: reading the SITL logs back.
//! - [`inprocess`]: the SITL lockstep loop (world + flight stack + MAVLink codec) in one
//!   process, for determinism checks and fast runs.
//! - [`missions`]: the paper's §4.3 orbit and square as MAVLink missions;
//!   [`fly_mission`]: flying them over MAVLink.
//! - [`bench`](mod@bench): the lockstep real-time factor, the pacing error, the mission upload and
//!   the autopilot's peak memory; [`bench_micro`]: control, physics and world steps;
//!   [`bench_report`]: the `sitl bench` table and JSON, and the RotorPy peer run.
//! - [`hover_circle`]: the hover-and-circle flight compared with RotorPy.
//! - [`campaign`]: robustness campaigns (parallel in-process flights over perturbation draws).
//! - [`tune`]: tuning the APID learning rates and sliding constants against a campaign.
//! - [`multi`]: `sitl up --vehicles N`, N pairs with PX4's multi-vehicle instance offsets.

pub mod bench;
pub mod bench_micro;
pub mod bench_report;
pub mod bench_swarm;
pub mod campaign;
pub mod flight_log;
pub mod fly;
pub mod fly_mission;
pub mod fly_offboard;
pub mod gcs;
pub mod harness;
pub mod hover_circle;
pub mod inprocess;
pub mod judge;
pub mod launcher;
pub mod metrics;
pub mod missions;
pub mod multi;
pub mod paper;
pub mod paths;
pub mod report;
pub mod scenarios;
pub mod trace;
pub mod tune;
