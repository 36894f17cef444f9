//! Start and stop the two SITL processes: the `simulator` (PX4 simulator-API server) and the
//! `autopilot` (which connects to it). Used by `sitl up`, `sitl fly`, `sitl bench` and the
//! end-to-end tests.
//!
//! The binaries are looked up next to the running executable (an installed or `cargo build`
//! tree puts `sitl`, `autopilot` and `simulator` in one folder; test executables live one
//! level deeper, in `deps/`). Every process is stopped on drop: nothing outlives its owner.

use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Why the processes could not be started or stopped.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// A binary is missing.
    #[error(
        "cannot find the `{name}` binary next to {searched}; build it first (cargo build --release)"
    )]
    MissingBinary {
        /// Which binary.
        name: String,
        /// Where it was looked for.
        searched: String,
    },
    /// Spawning failed.
    #[error("cannot start {name}: {source}")]
    Spawn {
        /// Which binary.
        name: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// No free instance number was found.
    #[error(
        "no free instance number in 100..=139 (each locked by another process, or one of TCP 4560+i, UDP 18570+i, 16500+i and 15500+i taken)"
    )]
    NoFreeInstance,
    /// No run of this many free consecutive instances from 140 on.
    #[error(
        "no {0} consecutive free instance numbers in 140..=253 (locked by another process, or a port taken)"
    )]
    NoFreeInstances(u16),
    /// An instance's lock file could not be opened or locked.
    #[error("instance lock {path}: {source}")]
    Lock {
        /// The lock file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Waiting on a process failed.
    #[error("waiting for {name}: {source}")]
    Wait {
        /// Which process.
        name: String,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Find a sibling binary `name` of the current executable (or of its parent folder).
pub fn binary(name: &str) -> Result<PathBuf, LaunchError> {
    let exe = std::env::current_exe().map_err(|e| LaunchError::Spawn {
        name: name.into(),
        source: e,
    })?;
    let file = format!("{name}{}", std::env::consts::EXE_SUFFIX);
    let mut searched = Vec::new();
    let mut dir = exe.parent();
    for _ in 0..2 {
        let Some(d) = dir else { break };
        let candidate = d.join(&file);
        if candidate.is_file() {
            return Ok(candidate);
        }
        searched.push(d.display().to_string());
        dir = d.parent();
    }
    Err(LaunchError::MissingBinary {
        name: name.into(),
        searched: searched.join(" or "),
    })
}

/// The lock file of instance `i`: `<temp dir>/mambo-sitl/instance-<i>.lock`. Every picker
/// of instances for tests (this launcher, `gcs-scripts/tests/conftest.py`) holds an
/// exclusive `flock` on it while the instance is in use, so that no two processes ever start
/// vehicles on one instance.
pub fn instance_lock_path(instance: u16) -> PathBuf {
    std::env::temp_dir()
        .join("mambo-sitl")
        .join(format!("instance-{instance}.lock"))
}

/// An exclusive `flock` on a file, released when dropped (or when the process ends,
/// however it ends: the kernel drops it with the file).
#[derive(Debug)]
pub struct FileLock {
    #[cfg(unix)]
    _file: nix::fcntl::Flock<std::fs::File>,
    #[cfg(not(unix))]
    _file: std::fs::File,
}

impl FileLock {
    /// Lock `path` (created, with its folder, if missing) without waiting: `Ok(None)` if
    /// another open file holds it.
    pub fn try_acquire(path: &Path) -> Result<Option<Self>, LaunchError> {
        let lock_err = |source| LaunchError::Lock {
            path: path.display().to_string(),
            source,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(lock_err)?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .map_err(lock_err)?;
        #[cfg(unix)]
        {
            use nix::fcntl::{Flock, FlockArg};
            match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
                Ok(locked) => Ok(Some(Self { _file: locked })),
                Err((_, nix::errno::Errno::EWOULDBLOCK)) => Ok(None),
                Err((_, errno)) => Err(lock_err(std::io::Error::from(errno))),
            }
        }
        #[cfg(not(unix))]
        {
            Ok(Some(Self { _file: file }))
        }
    }
}

/// An exclusive lock on one instance number ([`instance_lock_path`]), released when dropped.
#[derive(Debug)]
pub struct InstanceLock {
    instance: u16,
    _lock: FileLock,
}

impl InstanceLock {
    /// Lock `instance` without waiting: `Ok(None)` if another process holds it.
    pub fn try_acquire(instance: u16) -> Result<Option<Self>, LaunchError> {
        Ok(
            FileLock::try_acquire(&instance_lock_path(instance))?.map(|lock| Self {
                instance,
                _lock: lock,
            }),
        )
    }

    /// The locked instance number.
    pub fn instance(&self) -> u16 {
        self.instance
    }
}

/// The instances this process picked with [`free_instance`]: locked until the process ends.
static PICKED: std::sync::Mutex<Vec<InstanceLock>> = std::sync::Mutex::new(Vec::new());

/// Whether nothing listens on instance `i`'s four ports now (TCP 4560+i, UDP 18570+i and the
/// API link's two, [`autopilot::link::gcs::ports::api_ports`]). Only asked while holding the instance's lock: it skips instances a
/// program outside the lock scheme uses (a PX4 or a hand-started `sitl up`); such a program
/// starting in between makes a binary's bind fail, loudly, at start.
fn ports_free(i: u16) -> bool {
    let Some((api_bind, api_remote)) = autopilot::link::gcs::ports::api_ports(i) else {
        return false;
    };
    TcpListener::bind(("127.0.0.1", 4560 + i)).is_ok()
        && UdpSocket::bind(("127.0.0.1", 18570 + i)).is_ok()
        && UdpSocket::bind(("127.0.0.1", api_bind)).is_ok()
        && UdpSocket::bind(("127.0.0.1", api_remote)).is_ok()
}

/// `count` consecutive instances no other process uses, from 140 on (clear of
/// [`free_instance`]'s 100..=139 and the Python tests' 40..): the first one and their locks,
/// held until dropped. For a fleet in one process (`sitl bench`'s swarm row).
pub fn free_instances(count: u16) -> Result<(u16, Vec<InstanceLock>), LaunchError> {
    let mut base = 140u16;
    while u32::from(base) + u32::from(count) <= u32::from(crate::multi::MAX_INSTANCE) + 1 {
        let mut locks = Vec::with_capacity(usize::from(count));
        for i in base..base + count {
            match InstanceLock::try_acquire(i)? {
                Some(l) if ports_free(i) => locks.push(l),
                _ => break,
            }
        }
        if locks.len() == usize::from(count) {
            return Ok((base, locks));
        }
        base += locks.len() as u16 + 1;
    }
    Err(LaunchError::NoFreeInstances(count))
}

/// An instance number no other process uses: its lock ([`instance_lock_path`]) is taken and
/// held until this process ends, and its ports are free. Each call in a process takes a new
/// number, starting from a value derived from the process id so that parallel test processes
/// rarely even try the same lock.
pub fn free_instance() -> Result<u16, LaunchError> {
    let mut picked = PICKED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let start = (std::process::id() % 1000) as u16;
    let call = picked.len() as u16;
    // Instances 100..=139: the system id 1 + i stays clear of MAVSDK's own 245 and of the
    // ground stations' 255, and far from the instances people start by hand (0, 1, 2 …).
    // (PX4's API layout, 14580 + i -> 14540 + i, would cross for instances 40 apart; from
    // instance 40 on the API link uses 16500 + i -> 15500 + i, `gcs::ports`.)
    for k in 0..40u16 {
        let i = 100 + (start + call.wrapping_mul(13) + k * 7) % 40;
        if picked.iter().any(|l| l.instance == i) {
            continue;
        }
        let Some(lock) = InstanceLock::try_acquire(i)? else {
            continue;
        };
        if ports_free(i) {
            picked.push(lock);
            return Ok(i);
        }
    }
    Err(LaunchError::NoFreeInstance)
}

/// `--speed` of the simulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// As fast as the two processes go.
    Max,
    /// This many times real time.
    Factor(f64),
}

impl Speed {
    fn arg(self) -> String {
        match self {
            Speed::Max => "max".into(),
            Speed::Factor(f) => format!("{f}"),
        }
    }
}

/// How to start a SITL pair.
#[derive(Debug, Clone)]
pub struct SitlOptions {
    /// Instance number (ports 4560+i, 18570+i).
    pub instance: u16,
    /// Simulator pacing.
    pub speed: Speed,
    /// Seed of every random draw of the simulator.
    pub seed: u64,
    /// Control law override (apid, sta, tanh).
    pub controller: Option<String>,
    /// The configuration folder (`config/`).
    pub config_dir: PathBuf,
    /// Where the ground station listens (the autopilot's `--gcs-remote`).
    pub gcs_remote: Option<SocketAddr>,
    /// Simulator truth log (CSV).
    pub sim_log: Option<PathBuf>,
    /// Autopilot flight log (CSV).
    pub autopilot_log: Option<PathBuf>,
    /// The autopilot's ULog folder (`--log-dir`; None: its default, out/log under the
    /// working folder).
    pub log_dir: Option<PathBuf>,
    /// The autopilot's MAVLink FTP data folder (`--data-dir`).
    pub data_dir: Option<PathBuf>,
    /// Extra flags for the autopilot (`autopilot run ...`).
    pub autopilot_args: Vec<String>,
    /// Extra flags for the simulator (`simulator serve ...`).
    pub simulator_args: Vec<String>,
    /// Let the children's stderr through (otherwise it is discarded).
    pub show_output: bool,
    /// Write the autopilot's stderr to this file (its closing line has the run's figures).
    pub autopilot_stderr: Option<PathBuf>,
    /// Write the simulator's stderr to this file.
    pub simulator_stderr: Option<PathBuf>,
    /// Link the pair over this Unix-domain socket instead of TCP 4560 + instance
    /// (`simulator serve --unix`, `autopilot run --sim unix:`): the same bytes, a cheaper
    /// round trip.
    pub sim_unix: Option<PathBuf>,
}

impl SitlOptions {
    /// Defaults: instance 0, `--speed max`, seed 1, the shipped configuration.
    pub fn new(config_dir: &Path) -> Self {
        Self {
            instance: 0,
            speed: Speed::Max,
            seed: 1,
            controller: None,
            config_dir: config_dir.to_path_buf(),
            gcs_remote: None,
            sim_log: None,
            autopilot_log: None,
            log_dir: None,
            data_dir: None,
            autopilot_args: Vec::new(),
            simulator_args: Vec::new(),
            show_output: false,
            autopilot_stderr: None,
            simulator_stderr: None,
            sim_unix: None,
        }
    }

    /// The simulator's TCP address.
    pub fn sim_addr(&self) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], 4560 + self.instance))
    }

    /// The autopilot's GCS address.
    pub fn gcs_addr(&self) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], 18570 + self.instance))
    }
}

/// A running pair. Dropping it stops both.
pub struct Sitl {
    /// The simulator process.
    pub simulator: Child,
    /// The autopilot process.
    pub autopilot: Child,
    options: SitlOptions,
}

fn spawn(
    name: &str,
    args: &[String],
    show: bool,
    stderr_file: Option<&Path>,
) -> Result<Child, LaunchError> {
    let path = binary(name)?;
    let stderr = match stderr_file {
        Some(f) => Stdio::from(
            std::fs::File::create(f).map_err(|source| LaunchError::Spawn {
                name: name.into(),
                source,
            })?,
        ),
        None if show => Stdio::inherit(),
        None => Stdio::null(),
    };
    Command::new(&path)
        .args(args)
        .stdin(Stdio::null())
        .stdout(if show {
            Stdio::inherit()
        } else {
            Stdio::null()
        })
        .stderr(stderr)
        .spawn()
        .map_err(|source| LaunchError::Spawn {
            name: name.into(),
            source,
        })
}

impl Sitl {
    /// Start the simulator, then the autopilot (which connects to it and retries until it
    /// is up).
    pub fn start(options: SitlOptions) -> Result<Self, LaunchError> {
        let o = &options;
        let mut sim_args: Vec<String> = vec![
            "serve".into(),
            "--config".into(),
            o.config_dir.join("world/mambo.toml").display().to_string(),
            "--instance".into(),
            o.instance.to_string(),
            "--speed".into(),
            o.speed.arg(),
            "--seed".into(),
            o.seed.to_string(),
        ];
        if let Some(l) = &o.sim_log {
            sim_args.extend(["--log".into(), l.display().to_string()]);
        }
        if let Some(p) = &o.sim_unix {
            sim_args.extend(["--unix".into(), p.display().to_string()]);
        }
        sim_args.extend(o.simulator_args.iter().cloned());
        let mut ap_args: Vec<String> = vec![
            "run".into(),
            "--config".into(),
            o.config_dir
                .join("autopilot/mambo.toml")
                .display()
                .to_string(),
            "--instance".into(),
            o.instance.to_string(),
        ];
        // At a paced speed the simulator sleeps between steps: spinning for its next frame
        // would only burn CPU (sim_link_io::SpinGate would also stop it, after probes).
        if matches!(o.speed, Speed::Factor(_)) {
            ap_args.extend(["--spin-us".into(), "0".into()]);
        }
        if let Some(p) = &o.sim_unix {
            ap_args.extend(["--sim".into(), format!("unix:{}", p.display())]);
        }
        if let Some(c) = &o.controller {
            ap_args.extend(["--controller".into(), c.clone()]);
        }
        if let Some(g) = o.gcs_remote {
            ap_args.extend(["--gcs-remote".into(), g.to_string()]);
        }
        if let Some(l) = &o.autopilot_log {
            ap_args.extend(["--log".into(), l.display().to_string()]);
        }
        if let Some(d) = &o.log_dir {
            ap_args.extend(["--log-dir".into(), d.display().to_string()]);
        }
        if let Some(d) = &o.data_dir {
            ap_args.extend(["--data-dir".into(), d.display().to_string()]);
        }
        ap_args.extend(o.autopilot_args.iter().cloned());
        let mut simulator = spawn(
            "simulator",
            &sim_args,
            o.show_output,
            o.simulator_stderr.as_deref(),
        )?;
        let autopilot = match spawn(
            "autopilot",
            &ap_args,
            o.show_output,
            o.autopilot_stderr.as_deref(),
        ) {
            Ok(a) => a,
            Err(e) => {
                let _ = simulator.kill();
                let _ = simulator.wait();
                return Err(e);
            }
        };
        Ok(Self {
            simulator,
            autopilot,
            options,
        })
    }

    /// If either process has ended by itself: which one, its exit status and the last line
    /// of its stderr file (when [`SitlOptions`] gave one), e.g. the address a link could not
    /// bind; None while both run.
    pub fn ended(&mut self) -> Result<Option<String>, LaunchError> {
        let files = [
            ("autopilot", self.options.autopilot_stderr.clone()),
            ("simulator", self.options.simulator_stderr.clone()),
        ];
        for ((name, file), child) in files
            .into_iter()
            .zip([&mut self.autopilot, &mut self.simulator])
        {
            if let Some(status) = try_wait(child, name)? {
                let last_words = file
                    .and_then(|f| std::fs::read_to_string(f).ok())
                    .and_then(|t| t.lines().last().map(str::to_string))
                    .unwrap_or_default();
                return Ok(Some(format!("{name} ended ({status}): {last_words}")));
            }
        }
        Ok(None)
    }

    /// The options it was started with.
    pub fn options(&self) -> &SitlOptions {
        &self.options
    }

    /// Wait (bounded) for both to exit by themselves; returns their statuses, or None for a
    /// process still running at the deadline.
    pub fn wait_both(
        &mut self,
        wall_cap: Duration,
    ) -> Result<(Option<ExitStatus>, Option<ExitStatus>), LaunchError> {
        let deadline = Instant::now() + wall_cap;
        loop {
            let a = try_wait(&mut self.autopilot, "autopilot")?;
            let s = try_wait(&mut self.simulator, "simulator")?;
            if (a.is_some() && s.is_some()) || Instant::now() >= deadline {
                return Ok((a, s));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Stop gracefully, as Ctrl-C in a terminal does: SIGINT to both (each flushes its log,
    /// closes the link and exits 0), then kill whatever is left after 3 s.
    pub fn stop(self) -> Result<(Option<ExitStatus>, Option<ExitStatus>), LaunchError> {
        self.stop_within(Duration::from_secs(3))
    }

    /// [`Sitl::stop`] with `grace` instead of 3 s before the kill (a test's generous
    /// deadline: only a process that ignores SIGINT waits that long).
    pub fn stop_within(
        mut self,
        grace: Duration,
    ) -> Result<(Option<ExitStatus>, Option<ExitStatus>), LaunchError> {
        interrupt(&self.autopilot);
        interrupt(&self.simulator);
        let r = self.wait_both(grace)?;
        self.kill_all();
        Ok(r)
    }

    fn kill_all(&mut self) {
        for child in [&mut self.autopilot, &mut self.simulator] {
            if let Ok(None) = child.try_wait() {
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}

impl Drop for Sitl {
    fn drop(&mut self) {
        self.kill_all();
    }
}

/// Wait at most `wall_cap` for `child`; None if it is still running.
pub fn wait_timeout(
    child: &mut Child,
    name: &str,
    wall_cap: Duration,
) -> Result<Option<ExitStatus>, LaunchError> {
    let deadline = Instant::now() + wall_cap;
    loop {
        if let Some(s) = try_wait(child, name)? {
            return Ok(Some(s));
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn try_wait(child: &mut Child, name: &str) -> Result<Option<ExitStatus>, LaunchError> {
    child.try_wait().map_err(|source| LaunchError::Wait {
        name: name.into(),
        source,
    })
}

/// Stop (SIGSTOP) or continue (SIGCONT) a child, to simulate a hung process (Unix only).
pub fn pause(child: &Child, paused: bool) {
    #[cfg(unix)]
    {
        use nix::sys::signal::{Signal, kill};
        use nix::unistd::Pid;
        if let Ok(pid) = i32::try_from(child.id()) {
            let sig = if paused {
                Signal::SIGSTOP
            } else {
                Signal::SIGCONT
            };
            let _ = kill(Pid::from_raw(pid), sig);
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (child, paused);
    }
}

/// Send SIGINT (Ctrl-C) to a child, on Unix; elsewhere kill it.
pub fn interrupt(child: &Child) {
    #[cfg(unix)]
    {
        use nix::sys::signal::{Signal, kill};
        use nix::unistd::Pid;
        if let Ok(pid) = i32::try_from(child.id()) {
            let _ = kill(Pid::from_raw(pid), Signal::SIGINT);
        }
    }
    #[cfg(not(unix))]
    {
        let _ = child;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn a_locked_instance_is_refused_to_a_second_holder_until_the_first_lets_go() {
        // Far above any instance a picker uses, and one per process (parallel runs of this test).
        let i = 60_000 + (std::process::id() % 5000) as u16;
        let first = InstanceLock::try_acquire(i).unwrap().expect("a free lock");
        assert_eq!(first.instance(), i);
        // Another open file of the same lock (as another process would open it) is refused.
        assert!(InstanceLock::try_acquire(i).unwrap().is_none());
        drop(first);
        assert!(InstanceLock::try_acquire(i).unwrap().is_some());
    }

    #[test]
    fn picked_instances_are_distinct_locked_and_in_100_to_139() {
        let a = free_instance().unwrap();
        let b = free_instance().unwrap();
        assert_ne!(a, b);
        for i in [a, b] {
            assert!((100..=139).contains(&i), "{i}");
            // Held by this process until it ends: nobody else can take it.
            assert!(InstanceLock::try_acquire(i).unwrap().is_none(), "{i}");
        }
    }
}
