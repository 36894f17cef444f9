//! Mission transfers over a lossy link: a proxy drops 20 % and 40 % of the datagrams in both
//! directions between a ground station and the autopilot. A 50-item upload and download
//! either complete whole (the upload reads back identically, the download equals the stored
//! mission) or fail with a clear MAVLink result or timeout; the stored mission (checked over
//! a clean link) is always either the old one or the new one, never a mix. Both ends
//! re-send every 250 ms until 5 s pass without progress (PX4's timing). Success counts and
//! mean / max transfer times are printed and written to `target/e2e/lossy/results.txt`;
//! `LOSSY_TRIALS=20` runs 20 trials per level (the figures of docs/reliability.md).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use autopilot::mission::Item;
use e2e::{LossyProxy, options, out_dir, same_items, start};
use mavlink::dialects::common::MavMissionResult;
use sitl::gcs::Gcs;

/// 50 waypoints; `variant` makes two different missions.
fn mission(variant: u32) -> Vec<Item> {
    e2e::grid_mission(50, variant)
}

/// Trials per loss level: `LOSSY_TRIALS` (e.g. 20 for the figures in docs/reliability.md),
/// else the small sample of the test command.
fn trials(default: u32) -> u32 {
    std::env::var("LOSSY_TRIALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Successes and the seconds each took, of one direction at one loss level.
#[derive(Default)]
struct Tally {
    ok: u32,
    tried: u32,
    seconds: Vec<f64>,
}

impl Tally {
    fn line(&self, what: &str, loss: f64) -> String {
        // (An empty f64 sum is -0.0: no successes print as 0.0.)
        let mean = self.seconds.iter().sum::<f64>() / self.seconds.len().max(1) as f64 + 0.0;
        let max = self.seconds.iter().copied().fold(0.0, f64::max);
        format!(
            "{:>3.0}%  {what:<8}  {:>2}/{:<2}  mean {mean:>5.1} s  max {max:>5.1} s\n",
            loss * 100.0,
            self.ok,
            self.tried
        )
    }
}

#[test]
fn uploads_and_downloads_of_50_items_over_20_and_40_percent_loss_complete_whole() {
    let dir = out_dir("lossy");
    let mut o = options(9, &dir);
    // Real time: the transfers do not need a fast simulation, and on two cores a simulation
    // at full speed would take the CPU the links need.
    o.speed = sitl::launcher::Speed::Factor(1.0);
    let vehicle = o.gcs_addr();
    let mut report = String::new();
    let proxy = LossyProxy::start(vehicle, 0.0, 1);
    o.gcs_remote = Some(proxy.vehicle_side());
    let sitl = start(o);
    // A clean path for checking what is stored: the autopilot answers whoever asks.
    let mut clean = Gcs::bind(0, vehicle).unwrap();
    // A generous cap against hangs: both ends give up after 5 s without progress.
    let cap = Duration::from_secs(120);
    let mut stored = mission(0);
    {
        let mut first = Gcs::bind(0, proxy.client_side()).unwrap();
        first.heartbeat().unwrap();
        first
            .wait_until("telemetry", Duration::from_secs(30), |t| {
                t.system_id.is_some()
            })
            .unwrap();
        assert_eq!(
            first.upload_mission(&stored, cap).unwrap(),
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
    }
    proxy.stop();
    // The test command's sample: 1 trial each way at each level (about 60 s in all).
    for (r, (loss, n)) in [(0.20, trials(1)), (0.40, trials(1))]
        .into_iter()
        .enumerate()
    {
        let proxy = LossyProxy::start(vehicle, loss, 10 + r as u64);
        // The autopilot's unprompted traffic goes to whoever last wrote to it, so writing
        // through the proxy routes everything through it.
        let mut gcs = Gcs::bind(0, proxy.client_side()).unwrap();
        let (mut up, mut down) = (Tally::default(), Tally::default());
        for t in 0..n {
            let new = mission(1 + r as u32 * n + t);
            gcs.heartbeat().unwrap();
            let t0 = Instant::now();
            let result = gcs.upload_mission(&new, cap);
            let took = t0.elapsed().as_secs_f64();
            let now = clean.download_mission(Duration::from_secs(30)).unwrap();
            up.tried += 1;
            match result {
                Ok(MavMissionResult::MAV_MISSION_ACCEPTED) => {
                    if !same_items(&now, &new) {
                        let diff: Vec<String> = now
                            .iter()
                            .zip(&new)
                            .filter(|(a, b)| !a.same_bits(b))
                            .take(3)
                            .map(|(a, b)| format!("stored {a:?}\n  sent {b:?}"))
                            .collect();
                        panic!(
                            "accepted but stored differs (loss {loss}): {} stored, {} sent, trial {t}, same as before: {}\n{}",
                            now.len(),
                            new.len(),
                            same_items(&now, &stored),
                            diff.join("\n")
                        );
                    }
                    up.ok += 1;
                    up.seconds.push(took);
                    stored = new;
                }
                other => {
                    eprintln!("loss {loss}: upload failed cleanly after {took:.1} s: {other:?}");
                    // The autopilot may have completed it with its ACK lost: old or new,
                    // never a mix.
                    assert!(
                        same_items(&now, &stored) || same_items(&now, &new),
                        "a half-replaced mission after {other:?} (loss {loss})"
                    );
                    if same_items(&now, &new) {
                        stored = new;
                    }
                }
            }
            // The download over the same lossy path: whole and equal, or a clean failure.
            let t0 = Instant::now();
            let got = gcs.download_mission(cap);
            let took = t0.elapsed().as_secs_f64();
            down.tried += 1;
            match got {
                Ok(items) => {
                    assert!(
                        same_items(&items, &stored),
                        "a download that differs from the stored mission (loss {loss}, trial {t})"
                    );
                    down.ok += 1;
                    down.seconds.push(took);
                }
                Err(e) => eprintln!("loss {loss}: download failed cleanly after {took:.1} s: {e}"),
            }
        }
        let (passed, dropped) = proxy.stop();
        let lines = format!(
            "{}{}      ({dropped} of {} datagrams dropped)\n",
            up.line("upload", loss),
            down.line("download", loss),
            passed + dropped
        );
        eprint!("{lines}");
        report.push_str(&lines);
        // The targets: 20/20 at 20 %, at least 19/20 at 40 % (each way).
        let need = |k: u32| {
            if loss < 0.3 { k } else { k - k / 20 }
        };
        assert!(
            up.ok >= need(n) && down.ok >= need(n),
            "at {:.0} % loss: {}/{n} uploads, {}/{n} downloads\n{report}",
            loss * 100.0,
            up.ok,
            down.ok
        );
    }
    std::fs::write(dir.join("results.txt"), &report).unwrap();
    eprint!("{report}");
    sitl.stop().unwrap();
}
