//! The bare round trip of the simulator link: one process sends a 200-byte message, a
//! second one (this program started again as its child) answers with 100 bytes, N times,
//! over PX4's TCP or a Unix-domain socket, each side reading through [`SpinReader`] as the
//! lockstep loops do. No MAVLink and no flight: what is left of a lockstep step once both
//! processes' work is taken away (`docs/performance.md`, Two processes against one).
//!
//! ```text
//! cargo run --release -p sim-link-io --example pingpong -- tcp 100000 100
//! cargo run --release -p sim-link-io --example pingpong -- unix 100000 0
//! ```
//! Arguments: the transport, the round trips, the spin budget in µs (0: sleep in `recv`).

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use sim_link_io::{Endpoint, Listener, SpinReader, Stream};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: pingpong tcp|unix ROUND_TRIPS SPIN_US";
    let (kind, n, spin_us) = match args.as_slice() {
        [_, k, n, s] => (k.as_str(), n.parse::<u64>()?, s.parse::<u64>()?),
        [_, k, n, s, at] if at.starts_with("--answer=") => {
            let endpoint = parse_endpoint(k, &at["--answer=".len()..])?;
            return answer(&endpoint, n.parse()?, Duration::from_micros(s.parse()?));
        }
        _ => return Err(usage.into()),
    };
    let endpoint = match kind {
        "tcp" => Endpoint::Tcp("127.0.0.1:0".parse()?),
        "unix" => Endpoint::Unix(
            std::env::temp_dir().join(format!("pingpong-{}.sock", std::process::id())),
        ),
        _ => return Err(usage.into()),
    };
    let listener = Listener::bind(&endpoint)?;
    let at = match listener.endpoint()? {
        Endpoint::Tcp(a) => a.to_string(),
        Endpoint::Unix(p) => p.display().to_string(),
    };
    let mut child = std::process::Command::new(&args[0])
        .args([
            kind,
            &n.to_string(),
            &spin_us.to_string(),
            &format!("--answer={at}"),
        ])
        .spawn()?;
    let (stream, _) = listener.accept()?;
    let mut writer = stream.try_clone()?;
    let mut reader = SpinReader::new(stream, Duration::from_micros(spin_us));
    let (ping, mut pong) = ([7u8; 200], [0u8; 100]);
    let t0 = Instant::now();
    for _ in 0..n {
        writer.write_all(&ping)?;
        reader.read_exact(&mut pong)?;
    }
    let per_round_trip_us = t0.elapsed().as_secs_f64() * 1e6 / n.max(1) as f64;
    child.wait()?;
    println!("{kind}, spin {spin_us} us: {per_round_trip_us:.2} us per round trip over {n}");
    Ok(())
}

fn parse_endpoint(kind: &str, at: &str) -> Result<Endpoint, Box<dyn std::error::Error>> {
    Ok(match kind {
        "tcp" => Endpoint::Tcp(at.parse()?),
        _ => Endpoint::Unix(at.into()),
    })
}

/// The child: answer every 200-byte message with 100 bytes.
fn answer(endpoint: &Endpoint, n: u64, spin: Duration) -> Result<(), Box<dyn std::error::Error>> {
    let stream = Stream::connect(endpoint, Duration::from_secs(5))?;
    let mut writer = stream.try_clone()?;
    let mut reader = SpinReader::new(stream, spin);
    let (mut ping, pong) = ([0u8; 200], [9u8; 100]);
    for _ in 0..n {
        reader.read_exact(&mut ping)?;
        writer.write_all(&pong)?;
    }
    Ok(())
}
