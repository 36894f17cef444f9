//! A CSV file written in whole rows, at least once per simulated second and once per wall
//! second in which rows were written: the autopilot's flight log and the simulator's truth
//! log use it.
//!
//! Rows collect in memory and go to the operating system in one `write(2)` that ends on a row
//! boundary. A `kill -9` of the process therefore loses at most the last second of rows and
//! leaves no partial row: what was written sits in the kernel's page cache, which outlives
//! the process (a power cut or kernel crash can lose more; the logs are not fsynced).

use std::fs::File;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// When buffered rows are due for the OS: once `sim_period_us` of simulated time or
/// `wall_period` of wall time has passed since the last write. Pure: the caller passes the
/// wall time in.
#[derive(Debug, Clone, Copy)]
pub struct FlushClock {
    sim_period_us: u64,
    wall_period: Duration,
    last: Option<(u64, Instant)>,
}

impl FlushClock {
    /// Due every `sim_period_us` of simulated time and every `wall_period`.
    pub fn new(sim_period_us: u64, wall_period: Duration) -> Self {
        Self {
            sim_period_us,
            wall_period,
            last: None,
        }
    }

    /// A row of simulated time `sim_us` was just buffered at wall time `now`: true when the
    /// buffer should be written now (the clock then restarts from this row). The first row
    /// only starts the clock.
    pub fn due(&mut self, sim_us: u64, now: Instant) -> bool {
        let Some((sim0, wall0)) = self.last else {
            self.last = Some((sim_us, now));
            return false;
        };
        // A simulated clock that went backwards (a new run) also counts as due.
        let due = sim_us
            .checked_sub(sim0)
            .is_none_or(|d| d >= self.sim_period_us)
            || now.saturating_duration_since(wall0) >= self.wall_period;
        if due {
            self.last = Some((sim_us, now));
        }
        due
    }
}

/// Bytes buffered before a write regardless of the clocks (about a simulated second of rows
/// at the lockstep rate).
const BUFFER_LIMIT: usize = 256 * 1024;

/// A CSV file written in whole rows (crate doc): [`RowFile::row`] gives the buffer to append
/// one row to, [`RowFile::end_row`] writes the buffer when [`FlushClock`] says so.
pub struct RowFile {
    file: File,
    buf: Vec<u8>,
    clock: FlushClock,
}

impl RowFile {
    /// Create (truncate) `path`, write `header` and a newline to it at once, and flush rows
    /// every simulated second and every wall second.
    pub fn create(path: &Path, header: &str) -> std::io::Result<Self> {
        Self::with_clock(
            path,
            header,
            FlushClock::new(1_000_000, Duration::from_secs(1)),
        )
    }

    /// As [`RowFile::create`], with `clock` deciding when rows are written.
    pub fn with_clock(path: &Path, header: &str, clock: FlushClock) -> std::io::Result<Self> {
        Self::with_prefix(path, format!("{header}\n").as_bytes(), clock)
    }

    /// A file of binary records ("rows" are whole records, e.g. ULog messages): create
    /// `path` (failing if it exists: a log is never overwritten), write `prefix` at once, and
    /// write records as [`RowFile::create`] does.
    pub fn create_new(path: &Path, prefix: &[u8]) -> std::io::Result<Self> {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)?;
        Self::start(
            file,
            prefix,
            FlushClock::new(1_000_000, Duration::from_secs(1)),
        )
    }

    fn with_prefix(path: &Path, prefix: &[u8], clock: FlushClock) -> std::io::Result<Self> {
        Self::start(File::create(path)?, prefix, clock)
    }

    fn start(mut file: File, prefix: &[u8], clock: FlushClock) -> std::io::Result<Self> {
        file.write_all(prefix)?;
        Ok(Self {
            file,
            buf: Vec::with_capacity(BUFFER_LIMIT + 4096),
            clock,
        })
    }

    /// The buffer to append one row to (ending with `\n`), then call [`RowFile::end_row`].
    pub fn row(&mut self) -> &mut Vec<u8> {
        &mut self.buf
    }

    /// The row of simulated time `sim_us` is complete: write the buffer if it is due.
    pub fn end_row(&mut self, sim_us: u64) -> std::io::Result<()> {
        if self.clock.due(sim_us, Instant::now()) || self.buf.len() >= BUFFER_LIMIT {
            self.flush()?;
        }
        Ok(())
    }

    /// Write every buffered row to the OS now.
    pub fn flush(&mut self) -> std::io::Result<()> {
        if !self.buf.is_empty() {
            self.file.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }
}

impl Drop for RowFile {
    fn drop(&mut self) {
        let _ = self.flush();
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn temp_file(test: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("row-file-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("log.csv")
    }

    #[test]
    fn the_clock_is_due_after_a_simulated_second_or_a_wall_second_whichever_comes_first() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut c = FlushClock::new(1_000_000, Duration::from_secs(1));
        assert!(!c.due(5_000, t0), "the first row only starts the clock");
        assert!(!c.due(1_004_999, t0 + ms(10)));
        // Fast run: a simulated second in 10 ms of wall time.
        assert!(c.due(1_005_000, t0 + ms(10)));
        assert!(!c.due(1_500_000, t0 + ms(999)));
        // Slow run: a wall second with only 0.5 s simulated.
        assert!(c.due(1_505_000, t0 + ms(1010)));
        assert!(!c.due(1_510_000, t0 + ms(1020)));
        // A new run starting again at t = 0.
        assert!(c.due(0, t0 + ms(1030)));
    }

    #[test]
    fn rows_reach_the_file_in_whole_rows_once_a_simulated_second_has_passed() {
        let path = temp_file("rows");
        // The wall period is out of reach, so that a slow machine cannot flush early.
        let clock = FlushClock::new(1_000_000, Duration::from_secs(3600));
        let mut f = RowFile::with_clock(&path, "time_us,x", clock).unwrap();
        let on_disk = || std::fs::read_to_string(&path).unwrap();
        assert_eq!(on_disk(), "time_us,x\n", "the header is written at once");
        // 5 ms steps, as the lockstep loop: nothing reaches the file before 1 s simulated.
        for k in 0..200u64 {
            let t = k * 5000;
            let _ = writeln!(f.row(), "{t},{k}");
            f.end_row(t).unwrap();
        }
        assert_eq!(on_disk().lines().count(), 1);
        let _ = writeln!(f.row(), "1000000,200");
        f.end_row(1_000_000).unwrap();
        // Read as another process would after a kill: every row of the first second, the
        // last one complete.
        let text = on_disk();
        assert_eq!(text.lines().count(), 1 + 201);
        assert!(
            text.ends_with("1000000,200\n"),
            "{}",
            &text[text.len() - 30..]
        );
        // Dropping (a clean exit) writes the rest.
        let _ = writeln!(f.row(), "1005000,201");
        f.end_row(1_005_000).unwrap();
        assert_eq!(on_disk().lines().count(), 202);
        drop(f);
        assert!(on_disk().ends_with("1005000,201\n"));
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    #[test]
    fn the_clock_restarts_from_the_row_that_was_due() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut c = FlushClock::new(1_000_000, Duration::from_secs(1));
        assert!(!c.due(5_000, t0));
        assert!(!c.due(1_004_999, t0 + ms(10)));
        assert!(c.due(1_005_000, t0 + ms(10)));
        assert!(!c.due(1_500_000, t0 + ms(999)));
        assert!(c.due(1_505_000, t0 + ms(1010)));
        assert!(c.due(0, t0 + ms(1020)));
    }

    #[test]
    fn a_second_of_rows_reaches_the_file_whole_before_the_file_is_closed() {
        let dir = std::env::temp_dir().join(format!("simulator-rows-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("truth.csv");
        let clock = FlushClock::new(1_000_000, Duration::from_secs(3600));
        let mut f = RowFile::with_clock(&path, "time_us,x", clock).unwrap();
        let lines = || std::fs::read_to_string(&path).unwrap().lines().count();
        for k in 1..=200u64 {
            let _ = writeln!(f.row(), "{},{k}", k * 5000);
            f.end_row(k * 5000).unwrap();
        }
        // Rows at 5 ms … 1 s: the clock started at 5 ms, so 1.005 s is the first due row.
        assert_eq!(lines(), 1);
        let _ = writeln!(f.row(), "1005000,201");
        f.end_row(1_005_000).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 202);
        assert!(text.ends_with("1005000,201\n"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
