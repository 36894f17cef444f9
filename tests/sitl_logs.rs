//! No lost data (issue 5): the flight logs are written as the flight goes, so a `kill -9` of
//! either process leaves its log readable up to the last flushed simulated second, ending on
//! a whole row. The other process sees its peer go, ends by itself and writes its log to the
//! last step; that log tells the simulated time of the kill.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::time::Duration;

use e2e::{gcs_for, options, out_dir, start};
use sitl::flight_log::Table;
use sitl::gcs::Gcs;
use sitl::launcher::{Sitl, Speed, wait_timeout};

/// Simulated time the killed process's log may lag its peer's: the flush period (1 s) plus
/// one 5 ms step of the simulator's row being one step ahead of the autopilot's.
const MAX_LOSS_S: f64 = 1.0 + 0.0051;

/// A scripted hover (arm at 1 s, take off to 1 m, hold a minute) at twice real time, with a
/// ground station for the simulated time (telemetry).
fn hovering_pair(test: &str) -> (Sitl, Gcs, PathBuf) {
    let dir = out_dir(test);
    let mut o = options(4, &dir);
    o.speed = Speed::Factor(2.0);
    o.autopilot_stderr = Some(dir.join("autopilot-stderr.txt"));
    o.simulator_stderr = Some(dir.join("simulator-stderr.txt"));
    o.autopilot_args = ["--auto-takeoff", "1.0", "--auto-hold", "60"]
        .map(String::from)
        .to_vec();
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    gcs.heartbeat().unwrap();
    (sitl, gcs, dir)
}

/// Wait until the vehicle's telemetry shows 8.5 s: holding (armed at 1 s, 1 m climbed in
/// about 5 s), and most of a second after the logs' flush at 8 s, so that the kill finds
/// most of a second of rows not yet written.
fn wait_until_kill_time(gcs: &mut Gcs) {
    gcs.wait_sim_time(8_500, Duration::from_secs(60)).unwrap();
}

/// Simulated time of the last complete row of a log being written, s (None before one).
fn last_time_s(path: &Path) -> Option<f64> {
    let t = Table::read(path).ok()?.integers("time_us").ok()?;
    t.last().map(|us| *us as f64 * 1e-6)
}

/// The raw text of a log; it must end on a whole row.
fn whole_rows(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(
        text.ends_with('\n'),
        "{} ends in a partial row: {:?}",
        path.display(),
        &text[text.len().saturating_sub(80)..]
    );
    text
}

/// Every step from the first row to the last is there, 5 ms apart.
fn assert_contiguous(name: &str, t: &[u64]) {
    assert!(t.len() > 100, "{name}: {} rows", t.len());
    if let Some(w) = t.windows(2).find(|w| w[1] != w[0] + 5000) {
        panic!("{name}: a gap from {} to {} us", w[0], w[1]);
    }
}

#[test]
fn a_killed_autopilot_leaves_its_flight_log_readable_to_within_a_second_with_finite_gains() {
    let (mut sitl, mut gcs, dir) = hovering_pair("logs-kill-autopilot");
    let ap_log = dir.join("autopilot.csv");
    wait_until_kill_time(&mut gcs);
    let seen = last_time_s(&ap_log).expect("nothing in the flight log at 8.5 s");
    sitl.autopilot.kill().unwrap(); // SIGKILL
    let status = wait_timeout(&mut sitl.simulator, "simulator", Duration::from_secs(5))
        .unwrap()
        .expect("the simulator kept running after the autopilot died");
    assert_eq!(status.code(), Some(3), "simulator: {status}");

    // The simulator wrote its log to its last step: the world just after the autopilot's
    // last answer, the simulated time of the kill.
    let sim = Table::read(&dir.join("simulator.csv")).unwrap();
    let kill_s = *sim.integers("time_us").unwrap().last().unwrap() as f64 * 1e-6;

    whole_rows(&ap_log);
    let ap = Table::read(&ap_log).unwrap();
    let t = ap.integers("time_us").unwrap();
    assert_contiguous("autopilot.csv", &t);
    let last_s = *t.last().unwrap() as f64 * 1e-6;
    println!(
        "log showed {seen:.3} s at the kill; kill at {kill_s:.3} s simulated; log ends at \
         {last_s:.3} s ({:.0} ms lost)",
        (kill_s - last_s) * 1e3
    );
    assert!(last_s >= seen, "the log shrank: {last_s} < {seen}");
    assert!(
        kill_s - last_s <= MAX_LOSS_S,
        "lost {:.3} s of simulated time",
        kill_s - last_s
    );

    // The last row is of a flying APID: its gains, r̂ and s are numbers on every channel,
    // the STA columns NaN.
    let phase = ap.text("phase").unwrap();
    assert_eq!(phase.last().map(String::as_str), Some("Hold"));
    for axis in ["x", "y", "z", "roll", "pitch", "yaw"] {
        let unit = if ["x", "y", "z"].contains(&axis) {
            "m_s"
        } else {
            "rad_s"
        };
        for c in [
            format!("kp_{axis}"),
            format!("ki_{axis}"),
            format!("kd_{axis}"),
            format!("r_hat_{axis}"),
            format!("s_{axis}_{unit}"),
        ] {
            let v = *ap.numbers(&c).unwrap().last().unwrap();
            assert!(v.is_finite(), "{c} = {v}");
        }
        let v = *ap
            .numbers(&format!("sta_v_{axis}_{unit}2"))
            .unwrap()
            .last()
            .unwrap();
        assert!(v.is_nan(), "sta_v_{axis} = {v} under APID");
    }
    // The gains adapted in flight: k̂p of z is no longer its initial 0.8 (Parrot preset, M1).
    let kp_z = ap.numbers("kp_z").unwrap();
    assert_ne!(kp_z.last(), Some(&0.8), "kp_z never adapted");
    let ref_d = *ap.numbers("ref_d_m").unwrap().last().unwrap();
    assert!((ref_d + 1.0).abs() < 0.01, "hold reference {ref_d} m");
}

#[test]
fn a_killed_simulator_leaves_its_truth_log_readable_to_within_a_second() {
    let (mut sitl, mut gcs, dir) = hovering_pair("logs-kill-simulator");
    let sim_log = dir.join("simulator.csv");
    wait_until_kill_time(&mut gcs);
    let seen = last_time_s(&sim_log).expect("nothing in the truth log at 8.5 s");
    sitl.simulator.kill().unwrap(); // SIGKILL
    let status = wait_timeout(&mut sitl.autopilot, "autopilot", Duration::from_secs(5))
        .unwrap()
        .expect("the autopilot kept running after the simulator died");
    assert_eq!(status.code(), Some(3), "autopilot: {status}");

    // The autopilot wrote its log to the last frame it got: the simulated time of the kill.
    let ap_log = dir.join("autopilot.csv");
    whole_rows(&ap_log);
    let ap = Table::read(&ap_log).unwrap();
    let kill_s = *ap.integers("time_us").unwrap().last().unwrap() as f64 * 1e-6;

    whole_rows(&sim_log);
    let sim = Table::read(&sim_log).unwrap();
    let t = sim.integers("time_us").unwrap();
    assert_contiguous("simulator.csv", &t);
    let last_s = *t.last().unwrap() as f64 * 1e-6;
    println!(
        "log showed {seen:.3} s at the kill; kill at {kill_s:.3} s simulated; log ends at \
         {last_s:.3} s ({:.0} ms lost)",
        (kill_s - last_s) * 1e3
    );
    assert!(last_s >= seen, "the log shrank: {last_s} < {seen}");
    assert!(
        kill_s - last_s <= MAX_LOSS_S,
        "lost {:.3} s of simulated time",
        kill_s - last_s
    );
    // The rows are the flight's: hovering near 1 m (NED down −1 m) at the end.
    let d = *sim.numbers("pos_d_m").unwrap().last().unwrap();
    assert!((-1.1..-0.9).contains(&d), "pos_d_m {d}");
}

/// The size of the file at `path`, bytes (0 if absent).
fn size_of(path: &Path) -> u64 {
    std::fs::metadata(path).map_or(0, |m| m.len())
}

/// A full disk in flight (issue 18, finding 8): the autopilot's file-size limit is lowered
/// (`prlimit --fsize`, unprivileged, as `ulimit -f`) below the size of the CSV log and just
/// above the ULog's, so that every write past it fails with EFBIG. The flight goes on and
/// holds its altitude; a STATUSTEXT names each failed log once; the scripted landing ends
/// the run with exit code 4 and a message naming both logs.
#[test]
fn a_full_log_disk_in_flight_keeps_the_vehicle_flying_and_ends_with_exit_code_4() {
    let dir = out_dir("logs-disk-full");
    let mut o = options(4, &dir);
    o.speed = Speed::Factor(5.0);
    o.autopilot_stderr = Some(dir.join("autopilot-stderr.txt"));
    o.autopilot_args = [
        "--auto-takeoff",
        "1.0",
        "--auto-hold",
        "8",
        "--exit-after-landing",
    ]
    .map(String::from)
    .to_vec();
    let mut gcs = gcs_for(&mut o);
    let mut sitl = start(o);
    gcs.heartbeat().unwrap();
    let cap = Duration::from_secs(60);
    // Holding at 1 m (armed at 1 s, about 5 s to climb).
    gcs.wait_sim_time(6_500, cap).unwrap();
    let csv = dir.join("autopilot.csv");
    let ulog = sitl::fly::ulog_files(&dir.join("log"))
        .pop()
        .expect("no ULog while flying");
    let limit = size_of(&ulog) + 32 * 1024;
    assert!(size_of(&csv) > limit, "csv {} B", size_of(&csv));
    let pid = sitl.autopilot.id().to_string();
    let set = std::process::Command::new("prlimit")
        .args(["--pid", &pid, &format!("--fsize={limit}:{limit}")])
        .status()
        .expect("prlimit (util-linux) runs");
    assert!(set.success(), "prlimit: {set}");
    let failed_at_s = f64::from(gcs.telemetry().time_boot_ms.unwrap_or(0)) * 1e-3;
    // Until 12 s: both failures said, the altitude held all along.
    let mut lowest_m = f64::INFINITY;
    let deadline = std::time::Instant::now() + cap;
    loop {
        gcs.poll(Duration::from_millis(20)).unwrap();
        let t = gcs.telemetry();
        let now_s = f64::from(t.time_boot_ms.unwrap_or(0)) * 1e-3;
        if let Some(p) = t.pos_ned_m {
            lowest_m = lowest_m.min(-f64::from(p[2]));
        }
        if now_s >= 12.0 || std::time::Instant::now() > deadline {
            break;
        }
    }
    eprintln!(
        "the logs failed from {failed_at_s:.2} s; the lowest altitude until 12 s: {lowest_m:.3} m"
    );
    let texts = gcs.status_texts().to_vec();
    let count = |s: &str| texts.iter().filter(|t| t.contains(s)).count();
    assert_eq!(count("CSV flight log write failed"), 1, "{texts:?}");
    assert_eq!(count("Flight log write failed"), 1, "{texts:?}");
    assert!(
        lowest_m > 0.8,
        "the vehicle came down to {lowest_m} m after the logs failed at {failed_at_s} s"
    );
    let status = wait_timeout(&mut sitl.autopilot, "autopilot", cap)
        .unwrap()
        .expect("the autopilot did not end after its scripted landing");
    assert_eq!(status.code(), Some(4), "autopilot: {status}");
    let err = std::fs::read_to_string(dir.join("autopilot-stderr.txt")).unwrap();
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.contains("flight log write failed")
            && last.contains(&csv.display().to_string())
            && last.contains(".ulg"),
        "{last}"
    );
}
