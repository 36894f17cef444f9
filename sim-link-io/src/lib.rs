//! The byte stream of the simulator link, used by both ends (the `simulator`'s server and the
//! `autopilot`'s lockstep loop): PX4's TCP (port 4560 + i), or a Unix-domain stream socket,
//! which carries the same MAVLink bytes with about half the round-trip cost on one machine
//! (`docs/performance.md`, Benchmarks). Both are one ordered, reliable byte stream, so the
//! lockstep protocol above them is the same.

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[cfg(unix)]
use std::os::unix::net::{UnixListener, UnixStream};

pub mod spin_gate;
pub use spin_gate::SpinGate;

/// Where the simulator listens and the autopilot connects.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// TCP (PX4's simulator API).
    Tcp(SocketAddr),
    /// A Unix-domain stream socket at this path.
    Unix(PathBuf),
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::Tcp(a) => write!(f, "tcp:{a}"),
            Endpoint::Unix(p) => write!(f, "unix:{}", p.display()),
        }
    }
}

/// A connected simulator link.
#[derive(Debug)]
pub enum Stream {
    /// Over TCP (with `TCP_NODELAY`).
    Tcp(TcpStream),
    /// Over a Unix-domain socket.
    #[cfg(unix)]
    Unix(UnixStream),
}

#[cfg(not(unix))]
fn unsupported() -> io::Error {
    io::Error::new(
        io::ErrorKind::Unsupported,
        "Unix-domain sockets need a Unix system",
    )
}

impl Stream {
    /// Connect to `endpoint` within `timeout` (one attempt).
    pub fn connect(endpoint: &Endpoint, timeout: Duration) -> io::Result<Self> {
        match endpoint {
            Endpoint::Tcp(a) => {
                let s = TcpStream::connect_timeout(a, timeout)?;
                s.set_nodelay(true)?;
                Ok(Stream::Tcp(s))
            }
            #[cfg(unix)]
            Endpoint::Unix(p) => Ok(Stream::Unix(UnixStream::connect(p)?)),
            #[cfg(not(unix))]
            Endpoint::Unix(_) => Err(unsupported()),
        }
    }

    /// A second handle on the same connection (one for reading, one for writing).
    pub fn try_clone(&self) -> io::Result<Self> {
        match self {
            Stream::Tcp(s) => s.try_clone().map(Stream::Tcp),
            #[cfg(unix)]
            Stream::Unix(s) => s.try_clone().map(Stream::Unix),
        }
    }

    /// Blocking reads give up after `timeout` (None: never).
    pub fn set_read_timeout(&self, timeout: Option<Duration>) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.set_read_timeout(timeout),
            #[cfg(unix)]
            Stream::Unix(s) => s.set_read_timeout(timeout),
        }
    }

    /// Switch between blocking and non-blocking I/O.
    pub fn set_nonblocking(&self, on: bool) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.set_nonblocking(on),
            #[cfg(unix)]
            Stream::Unix(s) => s.set_nonblocking(on),
        }
    }

    /// Read what is there now, without waiting: `None` when nothing is (a non-blocking
    /// `recv`, on a socket left in blocking mode).
    #[cfg(unix)]
    fn read_now(&self, buf: &mut [u8]) -> Option<io::Result<usize>> {
        use nix::sys::socket::{MsgFlags, recv};
        use std::os::fd::AsRawFd;
        let fd = match self {
            Stream::Tcp(s) => s.as_raw_fd(),
            Stream::Unix(s) => s.as_raw_fd(),
        };
        match recv(fd, buf, MsgFlags::MSG_DONTWAIT) {
            Ok(n) => Some(Ok(n)),
            Err(nix::errno::Errno::EAGAIN | nix::errno::Errno::EINTR) => None,
            Err(e) => Some(Err(io::Error::from(e))),
        }
    }
}

/// The reading half of a simulator link that first asks the socket for up to `spin` without
/// sleeping, so that the peer's answer is read by a thread that is already running (waking a
/// sleeping thread costs more than a whole step on a small VM), then blocks as the stream
/// does (with its read timeout).
///
/// Each try is one non-blocking `recv`, which returns the bytes themselves: one system call
/// per try and none after the data came, where polling first and then reading took two.
/// Between tries the thread yields, so that on a machine whose other cores are busy the
/// peer, if it waits on this core, runs at once instead of after the spin.
#[derive(Debug)]
pub struct SpinReader {
    stream: Stream,
    spin: Duration,
}

impl SpinReader {
    /// Read `stream`, spinning for up to `spin` before each blocking read (zero: never).
    pub fn new(stream: Stream, spin: Duration) -> Self {
        Self { stream, spin }
    }

    /// The stream read.
    pub fn get_ref(&self) -> &Stream {
        &self.stream
    }

    /// Change the spin budget.
    pub fn set_spin(&mut self, spin: Duration) {
        self.spin = spin;
    }

    /// The spin budget.
    pub fn spin(&self) -> Duration {
        self.spin
    }
}

impl Read for SpinReader {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        #[cfg(unix)]
        if self.spin > Duration::ZERO && !buf.is_empty() {
            let until = Instant::now() + self.spin;
            loop {
                if let Some(r) = self.stream.read_now(buf) {
                    return r;
                }
                if Instant::now() >= until {
                    break;
                }
                std::thread::yield_now();
            }
        }
        self.stream.read(buf)
    }
}

impl Read for Stream {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Stream::Tcp(s) => s.read(buf),
            #[cfg(unix)]
            Stream::Unix(s) => s.read(buf),
        }
    }
}

impl Write for Stream {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self {
            Stream::Tcp(s) => s.write(buf),
            #[cfg(unix)]
            Stream::Unix(s) => s.write(buf),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.flush(),
            #[cfg(unix)]
            Stream::Unix(s) => s.flush(),
        }
    }
}

/// A listening simulator link.
#[derive(Debug)]
pub enum Listener {
    /// On TCP.
    Tcp(TcpListener),
    /// On a Unix-domain socket; the socket file is removed when this is dropped.
    #[cfg(unix)]
    Unix(UnixListener, PathBuf),
}

impl Listener {
    /// Listen on `endpoint`. A stale socket file left at a Unix path by a killed simulator
    /// is replaced; any other file there is an error (`AddrInUse`), never deleted.
    pub fn bind(endpoint: &Endpoint) -> io::Result<Self> {
        match endpoint {
            Endpoint::Tcp(a) => TcpListener::bind(a).map(Listener::Tcp),
            #[cfg(unix)]
            Endpoint::Unix(p) => {
                remove_stale_socket(p)?;
                Ok(Listener::Unix(UnixListener::bind(p)?, p.clone()))
            }
            #[cfg(not(unix))]
            Endpoint::Unix(_) => Err(unsupported()),
        }
    }

    /// Where it listens.
    pub fn endpoint(&self) -> io::Result<Endpoint> {
        match self {
            Listener::Tcp(l) => l.local_addr().map(Endpoint::Tcp),
            #[cfg(unix)]
            Listener::Unix(_, p) => Ok(Endpoint::Unix(p.clone())),
        }
    }

    /// Switch `accept` between blocking and non-blocking.
    pub fn set_nonblocking(&self, on: bool) -> io::Result<()> {
        match self {
            Listener::Tcp(l) => l.set_nonblocking(on),
            #[cfg(unix)]
            Listener::Unix(l, _) => l.set_nonblocking(on),
        }
    }

    /// Accept one connection; returns it and a description of the peer. TCP streams get
    /// `TCP_NODELAY`.
    pub fn accept(&self) -> io::Result<(Stream, String)> {
        match self {
            Listener::Tcp(l) => {
                let (s, peer) = l.accept()?;
                s.set_nodelay(true)?;
                Ok((Stream::Tcp(s), peer.to_string()))
            }
            #[cfg(unix)]
            Listener::Unix(l, p) => {
                let (s, _) = l.accept()?;
                Ok((Stream::Unix(s), format!("unix:{}", p.display())))
            }
        }
    }
}

#[cfg(unix)]
impl Drop for Listener {
    fn drop(&mut self) {
        if let Listener::Unix(_, p) = self {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Remove `p` if it is a socket nobody listens on.
#[cfg(unix)]
fn remove_stale_socket(p: &Path) -> io::Result<()> {
    use std::os::unix::fs::FileTypeExt;
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.file_type().is_socket() => {
            if UnixStream::connect(p).is_ok() {
                return Err(io::Error::new(
                    io::ErrorKind::AddrInUse,
                    format!("{} is in use by another simulator", p.display()),
                ));
            }
            std::fs::remove_file(p)
        }
        Ok(_) => Err(io::Error::new(
            io::ErrorKind::AddrInUse,
            format!("{} exists and is not a socket", p.display()),
        )),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn echo_once(endpoint: Endpoint) {
        let l = Listener::bind(&endpoint).unwrap();
        let at = l.endpoint().unwrap();
        let t = std::thread::spawn(move || {
            let (mut s, _) = l.accept().unwrap();
            let mut b = [0u8; 5];
            s.read_exact(&mut b).unwrap();
            s.write_all(&b).unwrap();
        });
        let mut c = Stream::connect(&at, Duration::from_secs(2)).unwrap();
        c.write_all(b"hello").unwrap();
        let mut r = SpinReader::new(c, Duration::from_millis(500));
        let mut b = [0u8; 5];
        r.read_exact(&mut b).unwrap();
        assert_eq!(&b, b"hello");
        t.join().unwrap();
    }

    #[test]
    fn both_transports_carry_the_bytes_both_ways() {
        echo_once(Endpoint::Tcp("127.0.0.1:0".parse().unwrap()));
        #[cfg(unix)]
        {
            let p = std::env::temp_dir().join(format!("sim-link-io-{}.sock", std::process::id()));
            echo_once(Endpoint::Unix(p.clone()));
            assert!(!p.exists(), "the listener removes its socket file");
        }
    }

    #[cfg(unix)]
    #[test]
    fn a_stale_socket_is_replaced_but_a_live_one_or_a_plain_file_is_refused() {
        let dir = std::env::temp_dir().join(format!("sim-link-io-stale-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let p = dir.join("sim.sock");
        let _ = std::fs::remove_file(&p);
        // A socket file nobody listens on (the listener is leaked without its Drop).
        std::mem::forget(UnixListener::bind(&p).unwrap());
        let live = Listener::bind(&Endpoint::Unix(p.clone()));
        // forget keeps the fd open, so it still accepts: refused.
        assert_eq!(live.unwrap_err().kind(), io::ErrorKind::AddrInUse);
        let plain = dir.join("plain");
        std::fs::write(&plain, b"x").unwrap();
        let e = Listener::bind(&Endpoint::Unix(plain.clone())).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::AddrInUse);
        assert!(plain.exists(), "never deleted");
        let gone = dir.join("gone.sock");
        {
            let l = UnixListener::bind(&gone).unwrap();
            drop(l);
        }
        assert!(gone.exists(), "std leaves the socket file");
        let l = Listener::bind(&Endpoint::Unix(gone.clone())).unwrap();
        drop(l);
        assert!(!gone.exists());
    }
}
