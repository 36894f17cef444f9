//! Telemetry at `--speed max`: each link streams every configured stream (PX4's "normal"
//! table on the GCS link, "onboard" on the API link) and never faster than its configured
//! wall-clock rate, however fast the simulation runs (a stream paced by simulated time would
//! come some hundred times faster); SET_MESSAGE_INTERVAL changes a rate on its link only and
//! turns on a stream that is off by default (HIGHRES_IMU on the GCS link).
//!
//! A machine under load can only deliver fewer messages, never more, so the checks are
//! upper bounds and presence, plus "faster than the default could ever be" for a raised
//! rate; the exact rates are checked on explicit time by `telemetry::Schedule`'s tests.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;
use std::net::UdpSocket;
use std::time::{Duration, Instant};

use autopilot::link::gcs::telemetry::{LinkProfile, Stream};
use autopilot::link::gcs::{Inbound, decode_datagram};
use e2e::{gcs_for, options, out_dir, start};
use mavlink::Message;
use sitl::gcs::MavCmd;

/// Count messages by id on `socket` for `window` of wall time.
fn count(socket: &UdpSocket, window: Duration) -> HashMap<u32, u32> {
    let mut n = HashMap::new();
    let mut buf = [0u8; 4096];
    let end = Instant::now() + window;
    while Instant::now() < end {
        if let Ok((len, _)) = socket.recv_from(&mut buf) {
            for i in decode_datagram(&buf[..len]) {
                if let Inbound::Message(_, m) = i {
                    *n.entry(m.message_id()).or_insert(0) += 1;
                }
            }
        }
    }
    n
}

fn check(name: &str, counts: &HashMap<u32, u32>, profile: LinkProfile, window_s: f64) {
    let bound = |hz: f64| 1.2 * hz * window_s + 1.0;
    for s in Stream::ALL {
        let hz = profile.default_rate_hz(s);
        // The gains are counted below; the targets are sent in flight only.
        let in_flight_only = matches!(
            s,
            Stream::PositionTarget | Stream::PositionTargetGlobal | Stream::AttitudeTarget
        );
        if hz < 1.0 || s == Stream::Gains || in_flight_only {
            continue;
        }
        let got = f64::from(counts.get(&s.message_id()).copied().unwrap_or(0));
        eprintln!(
            "{name}: {s:?} {:.1} Hz (configured {hz} Hz)",
            got / window_s
        );
        assert!(got >= 1.0, "{name} {s:?}: not streamed");
        assert!(
            got <= bound(hz),
            "{name} {s:?}: {got} in {window_s} s, configured {hz} Hz"
        );
    }
    // The gains come as 24 NAMED_VALUE_FLOAT per period (4 values × 6 APID channels).
    let hz = profile.default_rate_hz(Stream::Gains) * 24.0;
    let got = f64::from(counts.get(&251).copied().unwrap_or(0));
    eprintln!(
        "{name}: gains {:.1} msg/s (configured {hz})",
        got / window_s
    );
    assert!(got >= 24.0, "{name}: no full set of gains");
    assert!(
        got <= bound(hz) + 24.0,
        "{name} gains: {got} in {window_s} s"
    );
}

#[test]
fn streams_keep_their_wall_clock_rates_at_full_simulation_speed() {
    let dir = out_dir("telemetry");
    let mut o = options(5, &dir);
    // Where the API link sends (15500 + i for the test instances 100..=139, gcs::ports).
    let (_, api_remote) = autopilot::link::gcs::ports::api_ports(o.instance).unwrap();
    let api = UdpSocket::bind(("127.0.0.1", api_remote)).unwrap();
    api.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let mut gcs = gcs_for(&mut o);
    let _sitl = start(o);
    gcs.heartbeat().unwrap();
    gcs.wait_until("telemetry", Duration::from_secs(30), |t| {
        t.time_boot_ms.is_some_and(|ms| ms > 1000) && t.system_id.is_some()
    })
    .unwrap();
    // Count on both links at once, after draining what queued up while we waited.
    let window = Duration::from_secs(4);
    let gcs_socket = gcs.socket().try_clone().unwrap();
    let api_thread = std::thread::spawn(move || {
        let _ = count(&api, Duration::from_millis(500));
        count(&api, window)
    });
    let _ = count(&gcs_socket, Duration::from_millis(500));
    let gcs_counts = count(&gcs_socket, window);
    let api_counts = api_thread.join().unwrap();
    let sim_ms = gcs.telemetry().time_boot_ms.unwrap_or(0);
    check(
        "gcs",
        &gcs_counts,
        LinkProfile::Normal,
        window.as_secs_f64(),
    );
    check(
        "api",
        &api_counts,
        LinkProfile::Onboard,
        window.as_secs_f64(),
    );
    assert!(sim_ms > 0);
    // HIGHRES_IMU (105) is off in PX4's normal profile and on (50 Hz) in the onboard one.
    assert_eq!(
        gcs_counts.get(&105),
        None,
        "HIGHRES_IMU on the GCS link by default"
    );

    // SET_MESSAGE_INTERVAL: ATTITUDE (30) at 40 Hz and HIGHRES_IMU (105) at 50 Hz on the
    // GCS link.
    for (id, interval_us) in [(30.0, 25_000.0), (105.0, 20_000.0)] {
        gcs.command_accepted(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .unwrap();
    }
    let c = count(&gcs_socket, Duration::from_secs(2));
    let imu = f64::from(c.get(&105).copied().unwrap_or(0));
    eprintln!(
        "gcs: HIGHRES_IMU after SET_MESSAGE_INTERVAL {:.1} Hz",
        imu / 2.0
    );
    assert!(
        imu <= 1.2 * 50.0 * 2.0 + 1.0,
        "HIGHRES_IMU {imu} in 2 s after asking 50 Hz"
    );
    assert!(
        imu >= 0.25 * 50.0 * 2.0,
        "HIGHRES_IMU {imu} in 2 s after asking 50 Hz"
    );
    let got = f64::from(c.get(&30).copied().unwrap_or(0));
    eprintln!(
        "gcs: ATTITUDE after SET_MESSAGE_INTERVAL {:.1} Hz",
        got / 2.0
    );
    let default_hz = LinkProfile::Normal.default_rate_hz(Stream::Attitude);
    assert!(
        got <= 1.2 * 40.0 * 2.0 + 1.0,
        "ATTITUDE {got} in 2 s after asking 40 Hz"
    );
    assert!(
        got > 1.2 * default_hz * 2.0 + 1.0,
        "ATTITUDE {got} in 2 s: no faster than the default {default_hz} Hz"
    );
}
