//! Shared set-up of the end-to-end tests: the shipped configuration, a fresh output folder
//! per test, and a started SITL pair with a ground station.
//!
//! The tests start the real `simulator` and `autopilot` binaries of the same build (cargo
//! builds them for the `autopilot` and `simulator` packages' own integration tests, into the
//! folder above this test's executable). Run them through `cargo test --workspace`, as the
//! README's test command does; `cargo test -p e2e` alone would use whatever binaries were
//! built last.

use std::path::PathBuf;

use sitl::gcs::Gcs;
use sitl::launcher::{FileLock, Sitl, SitlOptions, Speed, free_instance};

/// The repository's `config/` folder.
pub fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("config")
}

/// An empty folder for one test's files: `target/e2e/<test>`, or, while another test
/// process (a parallel `cargo test`) holds that one, `target/e2e/<test>-<pid>`. The folder is
/// locked (`<folder>.lock`) until this process ends.
pub fn out_dir(test: &str) -> PathBuf {
    type Held = Vec<(String, PathBuf, FileLock)>;
    static HELD: std::sync::Mutex<Held> = std::sync::Mutex::new(Vec::new());
    let mut held = HELD
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = match held.iter().find(|(t, _, _)| t == test) {
        // Asked again by this process: the same folder, emptied again.
        Some((_, dir, _)) => dir.clone(),
        None => {
            let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join("target")
                .join("e2e");
            let lock = |d: &std::path::Path| {
                FileLock::try_acquire(&d.with_extension("lock")).unwrap_or_else(|e| panic!("{e}"))
            };
            let mut dir = root.join(test);
            let l = match lock(&dir) {
                Some(l) => l,
                None => {
                    dir = root.join(format!("{test}-{}", std::process::id()));
                    lock(&dir).unwrap_or_else(|| panic!("{} is locked", dir.display()))
                }
            };
            held.push((test.to_string(), dir.clone(), l));
            dir
        }
    };
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

/// Options for a pair at a free instance, `--speed max`, seed `seed`, logs in `dir`. The
/// instance is locked for this test process ([`free_instance`]): parallel test processes, and
/// the Python tests, never start a pair on it; a port that a program outside the lock holds
/// makes the binary that needs it exit at start, naming the address.
pub fn options(seed: u64, dir: &std::path::Path) -> SitlOptions {
    let mut o = SitlOptions::new(&config_dir());
    o.instance = free_instance().unwrap_or_else(|e| panic!("{e}"));
    o.speed = Speed::Max;
    o.seed = seed;
    o.sim_log = Some(dir.join("simulator.csv"));
    o.autopilot_log = Some(dir.join("autopilot.csv"));
    o.log_dir = Some(dir.join("log"));
    o
}

/// A ground station for `o` on a port the OS chose (bound, and held, before the autopilot
/// starts), with the autopilot told to send to it.
pub fn gcs_for(o: &mut SitlOptions) -> Gcs {
    let gcs = Gcs::bind(0, o.gcs_addr()).unwrap_or_else(|e| panic!("{e}"));
    o.gcs_remote = Some(gcs.local_addr().unwrap_or_else(|e| panic!("{e}")));
    gcs
}

/// Start a pair.
pub fn start(o: SitlOptions) -> Sitl {
    Sitl::start(o).unwrap_or_else(|e| panic!("{e}"))
}

/// A UDP proxy that drops a fraction of the datagrams in each direction, for lossy-link
/// tests. The client talks to [`LossyProxy::client_side`]; the vehicle is told to send to
/// [`LossyProxy::vehicle_side`] (`--gcs-remote`). Seeded, so a run repeats; stops when dropped.
pub struct LossyProxy {
    client_side: std::net::SocketAddr,
    vehicle_side: std::net::SocketAddr,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<(u64, u64)>>,
}

impl LossyProxy {
    /// Forward between a client and `vehicle`, dropping each datagram with `loss` (0..1).
    pub fn start(vehicle: std::net::SocketAddr, loss: f64, seed: u64) -> Self {
        use rand_core::{Rng, SeedableRng};
        use std::net::UdpSocket;
        let a = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
        let b = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
        for s in [&a, &b] {
            s.set_read_timeout(Some(std::time::Duration::from_millis(1)))
                .unwrap_or_else(|e| panic!("{e}"));
        }
        let client_side = a.local_addr().unwrap_or_else(|e| panic!("{e}"));
        let vehicle_side = b.local_addr().unwrap_or_else(|e| panic!("{e}"));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut drop_it = move || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 <= loss;
            let mut client: Option<std::net::SocketAddr> = None;
            let (mut passed, mut dropped) = (0u64, 0u64);
            let mut buf = [0u8; 4096];
            while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok((n, from)) = a.recv_from(&mut buf) {
                    client = Some(from);
                    if drop_it() {
                        dropped += 1;
                    } else {
                        passed += 1;
                        let _ = b.send_to(&buf[..n], vehicle);
                    }
                }
                if let Ok((n, _)) = b.recv_from(&mut buf)
                    && let Some(c) = client
                {
                    if drop_it() {
                        dropped += 1;
                    } else {
                        passed += 1;
                        let _ = a.send_to(&buf[..n], c);
                    }
                }
            }
            (passed, dropped)
        });
        Self {
            client_side,
            vehicle_side,
            stop,
            thread: Some(thread),
        }
    }

    /// Where the client sends.
    pub fn client_side(&self) -> std::net::SocketAddr {
        self.client_side
    }

    /// Where the vehicle sends (give it as `--gcs-remote`).
    pub fn vehicle_side(&self) -> std::net::SocketAddr {
        self.vehicle_side
    }

    /// Stop; (datagrams passed, datagrams dropped).
    pub fn stop(mut self) -> (u64, u64) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or((0, 0))
    }
}

/// Run `sitl fly <flight> --json --seed <seed> --out <out_dir(dir)>` with the shipped
/// configuration and return the one JSON object it prints (panics, with its output, if it
/// fails or prints anything else).
pub fn fly_json(flight: &str, seed: u64, dir: &str) -> serde_json::Value {
    let sitl = sitl::launcher::binary("sitl").unwrap_or_else(|e| panic!("{e}"));
    let out = std::process::Command::new(sitl)
        .args(["--config-dir", &config_dir().display().to_string()])
        .args([
            "fly",
            flight,
            "--json",
            "--seed",
            &seed.to_string(),
            "--out",
        ])
        .arg(out_dir(dir))
        .output()
        .unwrap_or_else(|e| panic!("sitl fly {flight}: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("sitl fly {flight} --json: {e}: {stdout}"))
}

/// `n` waypoints near Zürich at 1 m and up; `variant` moves them east, so that two missions
/// differ in every item. On the 1e-7 degree grid of MISSION_ITEM_INT, so that they travel
/// exactly (compare with [`same_items`]).
pub fn grid_mission(n: u16, variant: u32) -> Vec<autopilot::mission::Item> {
    use mavlink::dialects::common::{MavCmd, MavFrame};
    (0..n)
        .map(|k| autopilot::mission::Item {
            seq: k,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            current: k == 0,
            autocontinue: true,
            param: [0.0, 0.2, 0.0, f32::NAN],
            x: f64::from(473_977_420 + i32::from(k) * 10) / 1e7,
            y: f64::from(85_455_940 + variant as i32 * 10) / 1e7,
            z: 1.0 + f32::from(k) * 0.01,
        })
        .collect()
}

/// The same items, bit for bit (NaN parameters included).
pub fn same_items(a: &[autopilot::mission::Item], b: &[autopilot::mission::Item]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.same_bits(y))
}
