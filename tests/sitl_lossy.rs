//! Mission transfers over a lossy link: a proxy drops 5 %, 20 % and 40 % of the datagrams in
//! both directions between a ground station and the autopilot. A 50-item upload either
//! completes and reads back identically, or fails with a clear MAVLink result or timeout;
//! the stored mission (checked over a clean link) is always either the old one or the new
//! one, never a mix. Success rates and mean transfer times are printed and written to
//! `target/e2e/lossy/results.txt`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use autopilot::mission::Item;
use e2e::{LossyProxy, options, out_dir, start};
use mavlink::dialects::common::{MavCmd, MavFrame, MavMissionResult};
use sitl::gcs::Gcs;

/// 50 waypoints; `variant` makes two different missions.
fn mission(variant: u32) -> Vec<Item> {
    (0..50u16)
        .map(|k| Item {
            seq: k,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            current: k == 0,
            autocontinue: true,
            param: [0.0, 0.2, 0.0, f32::NAN],
            // On the 1e-7 degree grid of MISSION_ITEM_INT, so that they travel exactly.
            x: f64::from(473_977_420 + i32::from(k) * 10) / 1e7,
            y: f64::from(85_455_940 + variant as i32 * 10) / 1e7,
            z: 1.0 + f32::from(k) * 0.01,
        })
        .collect()
}

fn same(a: &[Item], b: &[Item]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.same_bits(y))
}

#[test]
fn uploads_over_5_20_and_40_percent_loss_complete_identically_or_fail_cleanly() {
    let dir = out_dir("lossy");
    let mut o = options(9, &dir);
    // Real time: the transfers do not need a fast simulation, and on two cores a simulation
    // at full speed would take the CPU the links need.
    o.speed = sitl::launcher::Speed::Factor(1.0);
    let vehicle = o.gcs_addr();
    let mut report = String::from("loss  trials  succeeded  mean upload s  downloads equal\n");
    let proxy = LossyProxy::start(vehicle, 0.0, 1);
    o.gcs_remote = Some(proxy.vehicle_side());
    let sitl = start(o);
    // A clean path for checking what is stored: the autopilot answers whoever asks.
    let mut clean = Gcs::bind(0, vehicle).unwrap();
    // A generous cap: the client fails on its own after 3 s without a request, and the
    // autopilot after 5 re-requests 250 ms apart.
    let cap = Duration::from_secs(60);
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
    for (r, loss) in [0.05, 0.20, 0.40].into_iter().enumerate() {
        let trials = if loss > 0.3 { 3u32 } else { 4u32 };
        let proxy = LossyProxy::start(vehicle, loss, 10 + r as u64);
        // The autopilot's unprompted traffic goes to whoever last wrote to it, so writing
        // through the proxy routes everything through it.
        let mut gcs = Gcs::bind(0, proxy.client_side()).unwrap();
        let (mut ok, mut total_s, mut downloads_equal) = (0u32, 0.0, 0u32);
        for t in 0..trials {
            let new = mission(1 + r as u32 * trials + t);
            gcs.heartbeat().unwrap();
            let t0 = Instant::now();
            let result = gcs.upload_mission(&new, cap);
            let took = t0.elapsed().as_secs_f64();
            let now = clean.download_mission(Duration::from_secs(10)).unwrap();
            match result {
                Ok(MavMissionResult::MAV_MISSION_ACCEPTED) => {
                    if !same(&now, &new) {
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
                            same(&now, &stored),
                            diff.join("\n")
                        );
                    }
                    ok += 1;
                    total_s += took;
                    stored = new;
                    if gcs
                        .download_mission(cap)
                        .is_ok_and(|got| same(&got, &stored))
                    {
                        downloads_equal += 1;
                    }
                }
                other => {
                    eprintln!("loss {loss}: upload failed cleanly: {other:?}");
                    // The autopilot may have completed it with its ACK lost: old or new,
                    // never a mix.
                    assert!(
                        same(&now, &stored) || same(&now, &new),
                        "a half-replaced mission after {other:?} (loss {loss})"
                    );
                    if same(&now, &new) {
                        stored = new;
                    }
                }
            }
        }
        let (passed, dropped) = proxy.stop();
        let line = format!(
            "{:>3.0}%  {trials:>6}  {ok:>9}  {:>13.2}  {downloads_equal:>15}   ({dropped} of {} datagrams dropped)\n",
            loss * 100.0,
            if ok > 0 {
                total_s / f64::from(ok)
            } else {
                f64::NAN
            },
            passed + dropped
        );
        eprint!("{line}");
        report.push_str(&line);
        if loss <= 0.05 {
            assert_eq!(ok, trials, "at {loss} loss every upload must succeed");
        }
    }
    std::fs::write(dir.join("results.txt"), &report).unwrap();
    eprint!("{report}");
    sitl.stop().unwrap();
}
