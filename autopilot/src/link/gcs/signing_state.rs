//! The signing timestamp kept across restarts: a small state file beside the key file.
//!
//! The MAVLink signing guide (<https://mavlink.io/en/guide/message_signing.html>, "Timestamp
//! Handling") asks a system to store its current timestamp regularly (at least once a
//! minute) and to start from the larger of the clock and the stored value; the C guide
//! (<https://mavlink.io/en/mavgen_c/message_signing_c.html>) leaves storing and restoring it
//! to each system. Without it, a vehicle restarted forgets its streams and takes again any
//! frame signed up to a minute before the restart (issue 18, finding 1).
//!
//! Here the file holds the newest timestamp sent or accepted ([`Signing::newest`]) and
//! whether the vehicle stopped cleanly. At start ([`resume`]) that value is the floor new
//! streams must be above ([`Signing::resume`]):
//! - stopped cleanly: the floor is the stored timestamp (written at shutdown, after the last
//!   frame);
//! - still marked running (a crash, `kill -9`): frames taken after the last periodic write
//!   are not in it, so the floor is also at least the wall clock at start ("boot-time
//!   rule"): nothing signed before the start is a new stream;
//! - no file: the first run with this key (or file), floor 0 as before;
//! - a file that is not a state file, or a file that cannot be written: a warning, and the
//!   boot-time rule.
//!
//! While frames flow the file is rewritten at most once a second ([`SAVE_PERIOD`]), on a
//! thread of its own ([`StateSaver`]), never under the flight stack's lock; always as a new
//! file fsynced and renamed over the old one, so a crash leaves the old or the new one.

use std::fmt;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::signing::{Signing, SigningKey};

/// The state file is rewritten at most this often while the newest timestamp moves.
pub const SAVE_PERIOD: Duration = Duration::from_secs(1);

/// A state file is at most this long.
const MAX_STATE_BYTES: u64 = 256;

/// The first word of the state file's one line.
const MAGIC: &str = "mavlink-signing-timestamp";

/// What the state file records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct State {
    /// The newest signing timestamp sent or accepted (10 µs units since 2015).
    pub newest: u64,
    /// The vehicle stopped cleanly after writing it.
    pub clean: bool,
}

impl State {
    /// The file's text: one line, `mavlink-signing-timestamp NEWEST clean|running`.
    pub fn render(&self) -> String {
        let how = if self.clean { "clean" } else { "running" };
        format!("{MAGIC} {} {how}\n", self.newest)
    }

    /// Read the file's text; `None` unless it is exactly one such line.
    pub fn parse(text: &str) -> Option<Self> {
        let line = text.strip_suffix('\n')?;
        let mut words = line.split(' ');
        if words.next()? != MAGIC {
            return None;
        }
        let digits = words.next()?;
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        let newest: u64 = digits.parse().ok().filter(|&n| n < 1 << 48)?;
        let clean = match words.next()? {
            "clean" => true,
            "running" => false,
            _ => return None,
        };
        words.next().is_none().then_some(Self { newest, clean })
    }
}

/// The default state file of a key file: `KEY.timestamp` for instance 0, `KEY-I.timestamp`
/// for instance I (each vehicle of `sitl up --vehicles N` keeps its own).
pub fn default_path(key_file: &Path, instance: u16) -> PathBuf {
    let mut name = key_file.as_os_str().to_os_string();
    if instance != 0 {
        name.push(format!("-{instance}"));
    }
    name.push(".timestamp");
    PathBuf::from(name)
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(".tmp");
    PathBuf::from(name)
}

/// What a state file holds.
#[derive(Debug, PartialEq, Eq)]
pub enum Loaded {
    /// There is none.
    Missing,
    /// A good one.
    Found(State),
    /// It cannot be read, or is not a state file (why).
    Bad(String),
}

/// Read the state file at `path`.
pub fn load(path: &Path) -> Loaded {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Loaded::Missing,
        Err(e) => return Loaded::Bad(format!("cannot read it: {e}")),
    };
    if !meta.is_file() || meta.len() > MAX_STATE_BYTES {
        return Loaded::Bad("not a signing state file".into());
    }
    match std::fs::read_to_string(path) {
        Ok(text) => match State::parse(&text) {
            Some(s) => Loaded::Found(s),
            None => Loaded::Bad("not a signing state file".into()),
        },
        Err(e) => Loaded::Bad(format!("cannot read it: {e}")),
    }
}

/// Write `state` to `path` atomically: a `.tmp` beside it (mode 0600), fsynced, renamed over
/// it, and the folder fsynced.
pub fn write_atomic(path: &Path, state: State) -> std::io::Result<()> {
    let tmp = tmp_path(path);
    let mut opts = std::fs::OpenOptions::new();
    opts.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        opts.mode(0o600);
    }
    let mut f = opts.open(&tmp)?;
    f.write_all(state.render().as_bytes())?;
    f.sync_all()?;
    drop(f);
    std::fs::rename(&tmp, path)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Ok(d) = std::fs::File::open(dir)
    {
        let _ = d.sync_all();
    }
    Ok(())
}

/// How the floor was chosen at start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Start {
    /// No state file: the first run with it.
    FirstRun,
    /// The last run stopped cleanly.
    AfterCleanStop,
    /// The last run did not stop cleanly (the boot-time rule applies too).
    AfterCrash,
    /// The file is not a state file (why): the boot-time rule.
    Bad(String),
    /// The file cannot be written (why): the boot-time rule, now and at the next start.
    Unwritable(String),
}

impl fmt::Display for Start {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::FirstRun => f.write_str("no state file yet (first run)"),
            Self::AfterCleanStop => f.write_str("the last run stopped cleanly"),
            Self::AfterCrash => f.write_str(
                "the last run did not stop cleanly: frames signed before this start are refused",
            ),
            Self::Bad(why) => write!(
                f,
                "{why}: ignored; frames signed before this start are refused"
            ),
            Self::Unwritable(why) => write!(
                f,
                "cannot write it ({why}): replays across restarts are refused only for frames \
                 signed before this start (use --signing-state FILE in a writable folder)"
            ),
        }
    }
}

/// The floor for new streams after a restart, from the state file at `path`, with `boot` the
/// wall clock now (timestamp units); marks the file "running" (the next start then knows
/// whether this run stopped cleanly).
pub fn resume(path: &Path, boot: u64) -> (u64, Start) {
    // A .tmp left by a crash mid-write is not the state: the rename never happened.
    let _ = std::fs::remove_file(tmp_path(path));
    let (floor, start) = match load(path) {
        Loaded::Missing => (0, Start::FirstRun),
        Loaded::Found(s) if s.clean => (s.newest, Start::AfterCleanStop),
        Loaded::Found(s) => (s.newest.max(boot), Start::AfterCrash),
        Loaded::Bad(why) => (boot, Start::Bad(why)),
    };
    let running = State {
        newest: floor,
        clean: false,
    };
    match write_atomic(path, running) {
        Ok(()) => (floor, start),
        Err(e) => (floor.max(boot), Start::Unwritable(e.to_string())),
    }
}

/// Signing for the links after a restart: [`resume`] from `state_file` (logged, with a
/// warning when the boot-time rule had to be used), and its saver. Without a state file the
/// floor is `boot`: nothing signed before this start is a new stream.
pub fn open(
    key: SigningKey,
    state_file: Option<&Path>,
    boot: u64,
) -> (Signing, Option<StateSaver>) {
    let Some(path) = state_file else {
        return (Signing::resume(key, boot), None);
    };
    let (floor, start) = resume(path, boot);
    match &start {
        Start::FirstRun | Start::AfterCleanStop => {
            tracing::info!(file = %path.display(), floor, "signing state: {start}");
        }
        Start::AfterCrash | Start::Bad(_) | Start::Unwritable(_) => {
            tracing::warn!(file = %path.display(), "signing state: {start}");
        }
    }
    let saver = match start {
        Start::Unwritable(_) => None,
        _ => Some(StateSaver::start(path.to_path_buf(), floor)),
    };
    (Signing::resume(key, floor), saver)
}

/// Writes the state file on a thread of its own: at most every [`SAVE_PERIOD`] while the
/// newest timestamp moves, and "clean" at the end ([`StateSaver::finish`]).
pub struct StateSaver {
    tx: Option<std::sync::mpsc::Sender<State>>,
    thread: Option<std::thread::JoinHandle<()>>,
    saved: u64,
    next: Instant,
}

impl StateSaver {
    /// A saver for `path`, which holds `saved` now.
    pub fn start(path: PathBuf, saved: u64) -> Self {
        let (tx, rx) = std::sync::mpsc::channel::<State>();
        let thread = std::thread::Builder::new()
            .name("signing-state".into())
            .spawn(move || {
                let mut warned = false;
                while let Ok(mut state) = rx.recv() {
                    while let Ok(newer) = rx.try_recv() {
                        state = newer;
                    }
                    match write_atomic(&path, state) {
                        Ok(()) => warned = false,
                        Err(e) if !warned => {
                            warned = true;
                            tracing::warn!("writing signing state {}: {e}", path.display());
                        }
                        Err(_) => {}
                    }
                }
            })
            .ok();
        Self {
            tx: Some(tx),
            thread,
            saved,
            next: Instant::now(),
        }
    }

    /// Called from the links' tick: queue a write of `newest` if it moved and the last one
    /// is [`SAVE_PERIOD`] old.
    pub fn tick(&mut self, newest: u64, now: Instant) {
        if newest == self.saved || now < self.next {
            return;
        }
        self.saved = newest;
        self.next = now + SAVE_PERIOD;
        if let Some(tx) = &self.tx {
            let _ = tx.send(State {
                newest,
                clean: false,
            });
        }
    }

    /// Write `newest` as a clean stop and wait for the thread.
    pub fn finish(mut self, newest: u64) {
        if let Some(tx) = self.tx.take() {
            let _ = tx.send(State {
                newest,
                clean: true,
            });
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("signing-state-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    const BOOT: u64 = 377_000_000_000;

    #[test]
    fn the_state_line_round_trips_and_anything_else_is_refused() {
        let s = State {
            newest: 123_456_789,
            clean: true,
        };
        assert_eq!(s.render(), "mavlink-signing-timestamp 123456789 clean\n");
        assert_eq!(State::parse(&s.render()), Some(s));
        let r = State {
            newest: 7,
            clean: false,
        };
        assert_eq!(State::parse(&r.render()), Some(r));
        for bad in [
            "",
            "mavlink-signing-timestamp 123456789 clean",
            "mavlink-signing-timestamp 123456789\n",
            "mavlink-signing-timestamp 12345",
            "mavlink-signing-timestamp  clean\n",
            "mavlink-signing-timestamp -5 clean\n",
            "mavlink-signing-timestamp 281474976710656 clean\n",
            "mavlink-signing-timestamp 1 clean extra\n",
            "mavlink-signing-timestamp 1 dirty\n",
            "other 1 clean\n",
        ] {
            assert_eq!(State::parse(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn the_default_path_is_beside_the_key_one_per_instance() {
        let k = Path::new("/etc/mambo/gcs.key");
        assert_eq!(
            default_path(k, 0),
            PathBuf::from("/etc/mambo/gcs.key.timestamp")
        );
        assert_eq!(
            default_path(k, 3),
            PathBuf::from("/etc/mambo/gcs.key-3.timestamp")
        );
    }

    #[test]
    fn the_floor_after_a_clean_stop_a_crash_a_first_run_and_a_bad_file() {
        let d = dir("floor");
        let p = d.join("k.timestamp");
        // First run: floor 0, the file now says running.
        assert_eq!(resume(&p, BOOT), (0, Start::FirstRun));
        assert_eq!(
            load(&p),
            Loaded::Found(State {
                newest: 0,
                clean: false
            })
        );
        // A clean stop at BOOT + 5: the floor is that, even if the clock went back.
        let stopped = State {
            newest: BOOT + 5,
            clean: true,
        };
        write_atomic(&p, stopped).unwrap();
        assert_eq!(resume(&p, BOOT - 1000), (BOOT + 5, Start::AfterCleanStop));
        // resume marked it running: starting again without a clean stop is a crash, and the
        // wall clock at start is the floor if it is later.
        assert_eq!(resume(&p, BOOT + 100), (BOOT + 100, Start::AfterCrash));
        assert_eq!(resume(&p, BOOT - 100), (BOOT + 100, Start::AfterCrash));
        // Garbage: the boot-time rule, and the file is replaced by a good one.
        std::fs::write(&p, "mavlink-signing-timestamp 12").unwrap();
        let (floor, start) = resume(&p, BOOT);
        assert_eq!(floor, BOOT);
        assert!(matches!(start, Start::Bad(_)), "{start:?}");
        assert!(matches!(load(&p), Loaded::Found(_)));
        // A stale .tmp is removed.
        std::fs::write(tmp_path(&p), "half").unwrap();
        let _ = resume(&p, BOOT);
        assert!(!tmp_path(&p).exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn an_unwritable_folder_falls_back_to_the_boot_time_rule() {
        use std::os::unix::fs::PermissionsExt as _;
        let d = dir("ro");
        let p = d.join("k.timestamp");
        write_atomic(
            &p,
            State {
                newest: BOOT - 50,
                clean: true,
            },
        )
        .unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o500)).unwrap();
        let (floor, start) = resume(&p, BOOT);
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o700)).unwrap();
        // Root ignores the folder's mode: then the write worked.
        if let Start::Unwritable(why) = &start {
            assert_eq!(floor, BOOT);
            assert!(start.to_string().contains("--signing-state"), "{why}");
        } else {
            assert_eq!((floor, start), (BOOT - 50, Start::AfterCleanStop));
        }
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_saver_writes_while_the_timestamp_moves_and_clean_at_the_end() {
        let d = dir("saver");
        let p = d.join("k.timestamp");
        let mut s = StateSaver::start(p.clone(), 10);
        let t0 = Instant::now();
        s.tick(10, t0);
        s.tick(20, t0);
        // At most once per SAVE_PERIOD.
        s.tick(30, t0 + SAVE_PERIOD / 2);
        assert_eq!(s.saved, 20);
        s.tick(40, t0 + SAVE_PERIOD);
        assert_eq!(s.saved, 40);
        s.finish(45);
        assert_eq!(
            load(&p),
            Loaded::Found(State {
                newest: 45,
                clean: true
            })
        );
        assert!(!tmp_path(&p).exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn open_resumes_signing_above_the_stored_timestamp() {
        let d = dir("open");
        let p = d.join("k.timestamp");
        write_atomic(
            &p,
            State {
                newest: BOOT + 9,
                clean: true,
            },
        )
        .unwrap();
        let key = SigningKey::from_passphrase("state test");
        let (s, saver) = open(key.clone(), Some(&p), BOOT);
        assert_eq!((s.floor(), s.newest()), (BOOT + 9, BOOT + 9));
        saver.unwrap().finish(s.newest());
        let (s, saver) = open(key, None, BOOT);
        assert_eq!(s.floor(), BOOT);
        assert!(saver.is_none());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
