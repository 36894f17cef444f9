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
    #[error("no free instance number (TCP 4560+i, UDP 18570+i, 14580+i and 14540+i all taken)")]
    NoFreeInstance,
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

/// An instance number whose ports (TCP 4560+i, UDP 18570+i) are free now. Each call in a
/// process takes a new number (parallel tests in one process never share one), starting
/// from a value derived from the process id so that parallel test processes rarely meet.
pub fn free_instance() -> Result<u16, LaunchError> {
    static CALLS: std::sync::atomic::AtomicU16 = std::sync::atomic::AtomicU16::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let start = (std::process::id() % 1000) as u16;
    // Instances 100..=139: the system id 1 + i stays clear of MAVSDK's own 245 and of the
    // ground stations' 255, and far from the instances people start by hand (0, 1, 2 …).
    // The API link binds 14580 + i and sends to 14540 + i, so instances 40 apart would
    // cross: a range 40 wide never holds two such.
    for k in 0..40u16 {
        let i = 100 + (start + call.wrapping_mul(13) + k * 7) % 40;
        let tcp = TcpListener::bind(("127.0.0.1", 4560 + i));
        let udp = UdpSocket::bind(("127.0.0.1", 18570 + i));
        let api = UdpSocket::bind(("127.0.0.1", 14580 + i));
        let api_remote = UdpSocket::bind(("127.0.0.1", 14540 + i));
        if tcp.is_ok() && udp.is_ok() && api.is_ok() && api_remote.is_ok() {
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
    pub fn stop(mut self) -> Result<(Option<ExitStatus>, Option<ExitStatus>), LaunchError> {
        interrupt(&self.autopilot);
        interrupt(&self.simulator);
        let r = self.wait_both(Duration::from_secs(3))?;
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
