//! FTP server tests: every opcode, every NAK path, the sandbox, repeats, bursts, CRC32 and
//! param.pck, against real temporary folders.

use std::fs;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use super::wire::{ACK, MAX_DATA, NAK};
use super::*;
use crate::params::{ParamTable, ParamValue};

const T0: u64 = 1_000;

fn stack_config() -> StackConfig {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/autopilot/mambo.toml"
    ));
    match StackConfig::load(path) {
        Ok(c) => c,
        Err(e) => panic!("mambo.toml: {e}"),
    }
}

/// A server over fresh `log/`, `data/` and an `outside/` folder it must never reach.
struct Fx {
    root: PathBuf,
    server: Server,
    cfg: StackConfig,
    seq: u16,
}

impl Fx {
    fn new(test: &str) -> Self {
        let root = std::env::temp_dir().join(format!("ftp-{}-{test}", std::process::id()));
        let _ = fs::remove_dir_all(&root);
        for d in ["log", "data", "outside"] {
            fs::create_dir_all(root.join(d)).unwrap();
        }
        fs::write(root.join("outside/secret.txt"), b"secret").unwrap();
        let server = Server::new(FtpConfig {
            log_dir: Some(root.join("log")),
            data_dir: Some(root.join("data")),
        });
        Self {
            root,
            server,
            cfg: stack_config(),
            seq: 0,
        }
    }

    fn data(&self) -> PathBuf {
        self.root.join("data")
    }

    fn log(&self) -> PathBuf {
        self.root.join("log")
    }

    /// Send a request with the next seq from the default client (245/190, session 0).
    fn op(&mut self, opcode: Opcode, offset: u32, data: &[u8]) -> Payload {
        self.seq += 1;
        let raw = raw(self.seq, 0, opcode.to_u8(), offset, data);
        self.one(&raw, T0)
    }

    /// Send raw bytes and expect exactly one reply.
    fn one(&mut self, raw: &[u8; PAYLOAD_LEN], now_ms: u64) -> Payload {
        let r = self.server.handle(client(245, 190), raw, now_ms, &self.cfg);
        assert_eq!(r.len(), 1, "{r:?}");
        r[0].payload.clone()
    }

    /// Poll until nothing more comes (at most `polls` times), every 2 ms from `now_ms`.
    fn drain(&mut self, now_ms: u64, polls: usize) -> Vec<Vec<Payload>> {
        let mut out = Vec::new();
        for i in 0..polls {
            let r = self.server.poll(now_ms + 2 * i as u64);
            if r.is_empty() {
                break;
            }
            out.push(r.into_iter().map(|r| r.payload).collect());
        }
        out
    }
}

impl Drop for Fx {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.root);
    }
}

fn client(system_id: u8, component_id: u8) -> Requester {
    Requester {
        link: 1,
        peer: SocketAddr::from(([127, 0, 0, 1], 14540)),
        system_id,
        component_id,
    }
}

fn raw(seq: u16, session: u8, opcode: u8, offset: u32, data: &[u8]) -> [u8; PAYLOAD_LEN] {
    Payload {
        seq,
        session,
        opcode,
        size: 0,
        req_opcode: 0,
        burst_complete: 0,
        offset,
        data: data.to_vec(),
    }
    .encode()
}

fn assert_ack(p: &Payload) {
    assert_eq!(p.opcode, ACK, "expected ACK, got {p:?}");
}

fn assert_nak(p: &Payload, nak: Nak) {
    assert_eq!(p.opcode, NAK, "expected NAK {nak:?}, got {p:?}");
    let want = match nak {
        Nak::FailErrno(e) => vec![nak.code(), e],
        _ => vec![nak.code()],
    };
    assert_eq!(p.data, want, "{p:?}");
}

fn u32_of(p: &Payload) -> u32 {
    u32::from_le_bytes([p.data[0], p.data[1], p.data[2], p.data[3]])
}

fn entries(p: &Payload) -> Vec<String> {
    p.data
        .split(|&b| b == 0)
        .filter(|e| !e.is_empty())
        .map(|e| String::from_utf8_lossy(e).into_owned())
        .collect()
}

fn pattern(n: usize) -> Vec<u8> {
    (0..n).map(|i| (i * 7 + i / 251) as u8).collect()
}

#[test]
fn none_is_acked_with_seq_plus_one_and_the_request_opcode() {
    let mut fx = Fx::new("none");
    let r = fx.one(&raw(41, 7, 0, 0, b""), T0);
    assert_ack(&r);
    assert_eq!((r.seq, r.session, r.req_opcode, r.size), (42, 7, 0, 0));
}

#[test]
fn seq_wraps_at_u16() {
    let mut fx = Fx::new("wrap");
    let r = fx.one(&raw(u16::MAX, 0, 0, 0, b""), T0);
    assert_eq!(r.seq, 0);
}

#[test]
fn root_lists_the_three_areas_then_eof() {
    let mut fx = Fx::new("root");
    let r = fx.op(Opcode::ListDirectory, 0, b"/");
    assert_ack(&r);
    assert_eq!(entries(&r), ["D@PARAM", "Ddata", "Dlog"]);
    assert_eq!(r.data, b"D@PARAM\0Ddata\0Dlog\0");
    // MAVSDK counts the NUL terminator in size: the same listing.
    let r = fx.op(Opcode::ListDirectory, 0, b"/\0");
    assert_eq!(entries(&r), ["D@PARAM", "Ddata", "Dlog"]);
    let r = fx.op(Opcode::ListDirectory, 3, b"/");
    assert_nak(&r, Nak::Eof);
}

#[test]
fn a_root_without_log_dir_lists_only_param_and_data() {
    let mut fx = Fx::new("nolog");
    fx.server = Server::new(FtpConfig {
        log_dir: None,
        data_dir: Some(fx.data()),
    });
    let r = fx.op(Opcode::ListDirectory, 0, b"");
    assert_eq!(entries(&r), ["D@PARAM", "Ddata"]);
    assert_nak(&fx.op(Opcode::ListDirectory, 0, b"/log"), Nak::FileNotFound);
}

#[test]
fn data_lists_files_with_sizes_dirs_and_skips_symlinks_and_hides_dot_files() {
    let mut fx = Fx::new("listdata");
    fs::write(fx.data().join("b.bin"), [0u8; 1234]).unwrap();
    fs::write(fx.data().join("a.txt"), b"hello").unwrap();
    fs::create_dir(fx.data().join("sub")).unwrap();
    fs::write(fx.data().join(".hidden"), b"x").unwrap();
    std::os::unix::fs::symlink(fx.root.join("outside"), fx.data().join("link")).unwrap();
    let r = fx.op(Opcode::ListDirectory, 0, b"/data");
    assert_ack(&r);
    assert_eq!(entries(&r), ["Fa.txt\t5", "Fb.bin\t1234", "S", "Dsub"]);
    let r = fx.op(Opcode::ListDirectory, 2, b"/data/");
    assert_eq!(entries(&r), ["S", "Dsub"]);
    assert_nak(&fx.op(Opcode::ListDirectory, 4, b"/data"), Nak::Eof);
}

#[test]
fn list_with_time_appends_size_and_modification_time() {
    let mut fx = Fx::new("listtime");
    fs::write(fx.data().join("f"), b"12345").unwrap();
    fs::create_dir(fx.data().join("d")).unwrap();
    let now_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs();
    let r = fx.op(Opcode::ListDirectoryWithTime, 0, b"/data");
    assert_eq!(r.req_opcode, 16);
    let e = entries(&r);
    assert_eq!(e.len(), 2);
    let d: Vec<&str> = e[0].split('\t').collect();
    let f: Vec<&str> = e[1].split('\t').collect();
    assert_eq!((d[0], d[1]), ("Dd", "0"));
    assert_eq!((f[0], f[1]), ("Ff", "5"));
    for t in [d[2], f[2]] {
        let t: u64 = t.parse().unwrap();
        assert!(t + 60 >= now_s && t <= now_s + 60, "{t} vs {now_s}");
    }
    let r = fx.op(Opcode::ListDirectoryWithTime, 0, b"/");
    assert_eq!(entries(&r), ["D@PARAM\t0\t0", "Ddata\t0\t0", "Dlog\t0\t0"]);
}

#[test]
fn an_empty_folder_lists_as_eof_at_index_zero() {
    let mut fx = Fx::new("empty");
    assert_nak(&fx.op(Opcode::ListDirectory, 0, b"/data"), Nak::Eof);
    // The log folder before the first log: listed in `/`, empty.
    fs::remove_dir(fx.log()).unwrap();
    assert_nak(&fx.op(Opcode::ListDirectory, 0, b"/log"), Nak::Eof);
    assert_nak(
        &fx.op(Opcode::OpenFileRO, 0, b"/log/x.ulg"),
        Nak::FileNotFound,
    );
}

#[test]
fn a_long_listing_spans_packets_and_every_entry_arrives_once() {
    let mut fx = Fx::new("longlist");
    for i in 0..60 {
        fs::write(fx.data().join(format!("file_{i:03}.dat")), vec![0u8; i]).unwrap();
    }
    let mut all = Vec::new();
    let mut packets = 0;
    loop {
        let r = fx.op(Opcode::ListDirectory, all.len() as u32, b"data");
        if r.opcode == NAK {
            assert_nak(&r, Nak::Eof);
            break;
        }
        assert!(r.data.len() <= MAX_DATA);
        packets += 1;
        all.extend(entries(&r));
        assert!(packets < 100);
    }
    assert_eq!(all.len(), 60);
    assert!(packets >= 4, "{packets} packets");
    assert_eq!(all[7], "Ffile_007.dat\t7");
}

#[test]
fn listing_a_file_or_a_missing_folder_is_refused() {
    let mut fx = Fx::new("listfile");
    fs::write(fx.data().join("f"), b"1").unwrap();
    assert_nak(
        &fx.op(Opcode::ListDirectory, 0, b"/data/f"),
        Nak::FailErrno(20),
    );
    assert_nak(
        &fx.op(Opcode::ListDirectory, 0, b"/data/none"),
        Nak::FileNotFound,
    );
}

#[test]
fn open_ro_acks_the_size_and_reads_chunks_until_eof() {
    let mut fx = Fx::new("read");
    let bytes = pattern(500);
    fs::write(fx.data().join("f.bin"), &bytes).unwrap();
    let r = fx.op(Opcode::OpenFileRO, 0, b"/data/f.bin\0");
    assert_ack(&r);
    assert_eq!((r.size, u32_of(&r)), (4, 500));
    let r = fx.op(Opcode::ReadFile, 0, &[]);
    assert_eq!(r.data, bytes[..239]);
    let mut req = raw(100, 0, Opcode::ReadFile.to_u8(), 480, &[]);
    req[4] = 100; // ask 100 bytes, 20 remain
    let r = fx.one(&req, T0);
    assert_eq!((r.offset, r.data.as_slice()), (480, &bytes[480..]));
    assert_nak(&fx.op(Opcode::ReadFile, 500, &[]), Nak::Eof);
    assert_ack(&fx.op(Opcode::TerminateSession, 0, &[]));
    assert_eq!(fx.server.open_sessions(), 0);
}

#[test]
fn opening_missing_files_and_folders_is_refused() {
    let mut fx = Fx::new("openmiss");
    assert_nak(
        &fx.op(Opcode::OpenFileRO, 0, b"/data/none"),
        Nak::FileNotFound,
    );
    assert_nak(&fx.op(Opcode::OpenFileRO, 0, b"/data"), Nak::FailErrno(21));
    assert_nak(&fx.op(Opcode::OpenFileRO, 0, b"/"), Nak::FailErrno(21));
    assert_nak(
        &fx.op(Opcode::OpenFileRO, 0, b"/@PARAM/x.pck"),
        Nak::FileNotFound,
    );
    assert_eq!(fx.server.open_sessions(), 0);
}

#[test]
fn reads_writes_and_bursts_on_a_session_not_open_are_invalid_session() {
    let mut fx = Fx::new("nosession");
    assert_nak(&fx.op(Opcode::ReadFile, 0, &[]), Nak::InvalidSession);
    assert_nak(&fx.op(Opcode::WriteFile, 0, b"x"), Nak::InvalidSession);
    assert_nak(&fx.op(Opcode::BurstReadFile, 0, &[]), Nak::InvalidSession);
    assert_nak(
        &fx.op(Opcode::TerminateSession, 0, &[]),
        Nak::InvalidSession,
    );
}

#[test]
fn burst_read_of_a_70_kb_file_is_byte_identical_with_consecutive_seqs() {
    let mut fx = Fx::new("burst");
    let bytes = pattern(70_000);
    fs::write(fx.data().join("big.bin"), &bytes).unwrap();
    assert_eq!(
        u32_of(&fx.op(Opcode::OpenFileRO, 0, b"/data/big.bin")),
        70_000
    );
    let mut got = Vec::new();
    let mut bursts = 0;
    let mut now = T0;
    while got.len() < bytes.len() {
        bursts += 1;
        assert!(bursts < 10, "too many bursts");
        fx.seq += 1;
        let req = raw(
            fx.seq,
            0,
            Opcode::BurstReadFile.to_u8(),
            got.len() as u32,
            &[],
        );
        assert!(
            fx.server
                .handle(client(245, 190), &req, now, &fx.cfg)
                .is_empty()
        );
        let mut expect_seq = fx.seq.wrapping_add(1);
        loop {
            let r = fx.server.poll(now);
            now += 2;
            assert!(!r.is_empty(), "burst stalled at {}", got.len());
            assert!(r.len() <= BURST_PACKETS_PER_POLL);
            let mut complete = false;
            for p in r {
                let p = p.payload;
                assert_ack(&p);
                assert_eq!(
                    (p.seq, p.req_opcode, p.offset),
                    (expect_seq, 15, got.len() as u32)
                );
                expect_seq = expect_seq.wrapping_add(1);
                got.extend_from_slice(&p.data);
                complete = p.burst_complete == 1;
            }
            if complete {
                break;
            }
        }
    }
    assert_eq!(got, bytes);
    // 32 KiB bursts: 70 000 B needs three.
    assert_eq!(bursts, 3);
    // The last packet was short: nothing more is sent.
    assert!(fx.server.poll(now).is_empty());
}

#[test]
fn a_burst_at_the_end_of_the_file_is_a_nak_eof() {
    let mut fx = Fx::new("bursteof");
    fs::write(fx.data().join("f"), pattern(478)).unwrap();
    fx.op(Opcode::OpenFileRO, 0, b"/data/f");
    fx.seq += 1;
    let req = raw(fx.seq, 0, Opcode::BurstReadFile.to_u8(), 0, &[]);
    fx.server.handle(client(245, 190), &req, T0, &fx.cfg);
    let packets: Vec<Payload> = fx.drain(T0, 10).concat();
    // 478 = 2 × 239: the second packet is full and ends the burst.
    assert_eq!(packets.len(), 2);
    assert_eq!((packets[1].burst_complete, packets[1].data.len()), (1, 239));
    fx.seq += 1;
    let req = raw(fx.seq, 0, Opcode::BurstReadFile.to_u8(), 478, &[]);
    fx.server.handle(client(245, 190), &req, T0, &fx.cfg);
    let packets: Vec<Payload> = fx.drain(T0, 10).concat();
    assert_eq!(packets.len(), 1);
    assert_nak(&packets[0], Nak::Eof);
    assert_eq!(packets[0].offset, 478);
}

#[test]
fn burst_packet_size_follows_the_request_size() {
    let mut fx = Fx::new("burstsize");
    fs::write(fx.data().join("f"), pattern(1000)).unwrap();
    fx.op(Opcode::OpenFileRO, 0, b"/data/f");
    let mut req = raw(50, 0, Opcode::BurstReadFile.to_u8(), 0, &[]);
    req[4] = 100;
    fx.server.handle(client(245, 190), &req, T0, &fx.cfg);
    let packets: Vec<Payload> = fx.drain(T0, 10).concat();
    assert_eq!(packets.len(), 10);
    assert!(packets.iter().all(|p| p.data.len() == 100));
}

#[test]
fn create_write_terminate_commits_the_file_only_at_terminate() {
    let mut fx = Fx::new("upload");
    let bytes = pattern(600);
    assert_ack(&fx.op(Opcode::CreateFile, 0, b"/data/up.bin\0"));
    for (i, chunk) in bytes.chunks(MAX_DATA).enumerate() {
        let r = fx.op(Opcode::WriteFile, (i * MAX_DATA) as u32, chunk);
        assert_ack(&r);
        assert_eq!(r.offset, (i * MAX_DATA) as u32);
    }
    assert!(!fx.data().join("up.bin").exists());
    // The staging file is hidden from listings.
    assert_nak(&fx.op(Opcode::ListDirectory, 0, b"/data"), Nak::Eof);
    assert_ack(&fx.op(Opcode::TerminateSession, 0, &[]));
    assert_eq!(fs::read(fx.data().join("up.bin")).unwrap(), bytes);
    assert_eq!(fs::read_dir(fx.data()).unwrap().count(), 1);
}

#[test]
fn reset_sessions_commits_uploads_and_closes_only_the_requesters_sessions() {
    let mut fx = Fx::new("reset");
    fs::write(fx.data().join("r"), b"abc").unwrap();
    let other = client(255, 230);
    let open = raw(1, 9, Opcode::OpenFileRO.to_u8(), 0, b"/data/r");
    assert_ack(&fx.server.handle(other, &open, T0, &fx.cfg)[0].payload);
    assert_ack(&fx.op(Opcode::CreateFile, 0, b"/data/q"));
    fx.op(Opcode::WriteFile, 0, b"xyz");
    assert_eq!(fx.server.open_sessions(), 2);
    assert_ack(&fx.op(Opcode::ResetSessions, 0, &[]));
    assert_eq!(fx.server.open_sessions(), 1);
    assert_eq!(fs::read(fx.data().join("q")).unwrap(), b"xyz");
    let read = raw(2, 9, Opcode::ReadFile.to_u8(), 0, &[]);
    assert_eq!(
        fx.server.handle(other, &read, T0, &fx.cfg)[0].payload.data,
        b"abc"
    );
}

#[test]
fn create_never_replaces_an_existing_file() {
    let mut fx = Fx::new("exists");
    fs::write(fx.data().join("keep"), b"old").unwrap();
    assert_nak(
        &fx.op(Opcode::CreateFile, 0, b"/data/keep"),
        Nak::FileExists,
    );
    assert_eq!(fs::read(fx.data().join("keep")).unwrap(), b"old");
    assert_eq!(fx.server.open_sessions(), 0);
}

#[test]
fn a_file_appearing_during_an_upload_is_not_overwritten_at_commit() {
    let mut fx = Fx::new("race");
    assert_ack(&fx.op(Opcode::CreateFile, 0, b"/data/x"));
    fx.op(Opcode::WriteFile, 0, b"new");
    fs::write(fx.data().join("x"), b"other").unwrap();
    assert_nak(&fx.op(Opcode::TerminateSession, 0, &[]), Nak::FileExists);
    assert_eq!(fs::read(fx.data().join("x")).unwrap(), b"other");
    assert_eq!(fs::read_dir(fx.data()).unwrap().count(), 1);
}

#[test]
fn create_in_a_missing_folder_is_file_not_found() {
    let mut fx = Fx::new("noparent");
    assert_nak(
        &fx.op(Opcode::CreateFile, 0, b"/data/no/f"),
        Nak::FileNotFound,
    );
}

#[test]
fn an_upload_that_times_out_leaves_no_file_and_no_staging_file() {
    let mut fx = Fx::new("timeout");
    assert_ack(&fx.op(Opcode::CreateFile, 0, b"/data/half"));
    fx.op(Opcode::WriteFile, 0, &pattern(239));
    assert!(fx.server.poll(T0 + SESSION_TIMEOUT_MS).is_empty());
    assert_eq!(fx.server.open_sessions(), 1);
    fx.server.poll(T0 + SESSION_TIMEOUT_MS + 1);
    assert_eq!(fx.server.open_sessions(), 0);
    assert_eq!(fs::read_dir(fx.data()).unwrap().count(), 0);
    assert_nak(&fx.op(Opcode::WriteFile, 239, b"late"), Nak::InvalidSession);
}

#[test]
fn a_read_session_times_out_after_5_s_idle() {
    let mut fx = Fx::new("rtimeout");
    fs::write(fx.data().join("f"), b"1").unwrap();
    fx.op(Opcode::OpenFileRO, 0, b"/data/f");
    fx.server.poll(T0 + 5_001);
    assert_nak(&fx.op(Opcode::ReadFile, 0, &[]), Nak::InvalidSession);
}

#[test]
fn open_wo_creates_or_modifies_in_place() {
    let mut fx = Fx::new("wo");
    fs::write(fx.data().join("f"), b"0123456789").unwrap();
    assert_ack(&fx.op(Opcode::OpenFileWO, 0, b"/data/f"));
    assert_ack(&fx.op(Opcode::WriteFile, 2, b"ab"));
    assert_ack(&fx.op(Opcode::TerminateSession, 0, &[]));
    assert_eq!(fs::read(fx.data().join("f")).unwrap(), b"01ab456789");
    assert_ack(&fx.op(Opcode::OpenFileWO, 0, b"/data/g"));
    assert_ack(&fx.op(Opcode::WriteFile, 0, b"new"));
    assert_ack(&fx.op(Opcode::TerminateSession, 0, &[]));
    assert_eq!(fs::read(fx.data().join("g")).unwrap(), b"new");
    assert_nak(&fx.op(Opcode::OpenFileWO, 0, b"/data"), Nak::FileProtected);
}

#[test]
fn writing_to_a_read_session_is_invalid_session() {
    let mut fx = Fx::new("wro");
    fs::write(fx.data().join("f"), b"1").unwrap();
    fx.op(Opcode::OpenFileRO, 0, b"/data/f");
    assert_nak(&fx.op(Opcode::WriteFile, 0, b"x"), Nak::InvalidSession);
    assert_eq!(fs::read(fx.data().join("f")).unwrap(), b"1");
}

#[test]
fn log_is_read_and_remove_only() {
    let mut fx = Fx::new("logro");
    fs::create_dir(fx.log().join("2026-12-24")).unwrap();
    fs::write(fx.log().join("2026-12-24/10_00_00.ulg"), b"ULog").unwrap();
    for op in [
        Opcode::CreateFile,
        Opcode::OpenFileWO,
        Opcode::CreateDirectory,
    ] {
        assert_nak(&fx.op(op, 0, b"/log/new"), Nak::FileProtected);
    }
    assert_nak(
        &fx.op(Opcode::TruncateFile, 0, b"/log/2026-12-24/10_00_00.ulg"),
        Nak::FileProtected,
    );
    assert_nak(
        &fx.op(
            Opcode::Rename,
            0,
            b"/log/2026-12-24/10_00_00.ulg\0/log/x.ulg",
        ),
        Nak::FileProtected,
    );
    let r = fx.op(Opcode::ListDirectory, 0, b"/log/2026-12-24");
    assert_eq!(entries(&r), ["F10_00_00.ulg\t4"]);
    // Not while it is the flight log being written.
    fx.server
        .set_log_in_progress(Some("2026-12-24/10_00_00.ulg"));
    assert_nak(
        &fx.op(Opcode::RemoveFile, 0, b"/log/2026-12-24/10_00_00.ulg"),
        Nak::FileProtected,
    );
    fx.server.set_log_in_progress(None);
    assert_ack(&fx.op(Opcode::RemoveFile, 0, b"/log/2026-12-24/10_00_00.ulg"));
    assert_ack(&fx.op(Opcode::RemoveDirectory, 0, b"/log/2026-12-24"));
    assert_eq!(fs::read_dir(fx.log()).unwrap().count(), 0);
}

#[test]
fn area_folders_and_param_pck_cannot_be_changed() {
    let mut fx = Fx::new("areas");
    assert_nak(
        &fx.op(Opcode::RemoveDirectory, 0, b"/data"),
        Nak::FileProtected,
    );
    assert_nak(
        &fx.op(Opcode::RemoveDirectory, 0, b"/log"),
        Nak::FileProtected,
    );
    assert_nak(
        &fx.op(Opcode::CreateDirectory, 0, b"/data"),
        Nak::FileProtected,
    );
    assert_nak(
        &fx.op(Opcode::CreateFile, 0, b"/@PARAM/param.pck"),
        Nak::FileProtected,
    );
    assert_nak(
        &fx.op(Opcode::RemoveFile, 0, b"/@PARAM/param.pck"),
        Nak::FileProtected,
    );
    assert_nak(
        &fx.op(Opcode::CreateDirectory, 0, b"/new"),
        Nak::FileProtected,
    );
    assert!(fx.data().is_dir() && fx.log().is_dir());
}

#[test]
fn remove_file_removes_and_reports_missing_files_and_folders() {
    let mut fx = Fx::new("rm");
    fs::write(fx.data().join("f"), b"1").unwrap();
    fs::create_dir(fx.data().join("d")).unwrap();
    assert_ack(&fx.op(Opcode::RemoveFile, 0, b"/data/f"));
    assert!(!fx.data().join("f").exists());
    assert_nak(&fx.op(Opcode::RemoveFile, 0, b"/data/f"), Nak::FileNotFound);
    assert_nak(
        &fx.op(Opcode::RemoveFile, 0, b"/data/d"),
        Nak::FailErrno(21),
    );
}

#[test]
fn directories_are_created_once_and_removed_when_empty() {
    let mut fx = Fx::new("dirs");
    assert_ack(&fx.op(Opcode::CreateDirectory, 0, b"/data/d"));
    assert!(fx.data().join("d").is_dir());
    assert_nak(
        &fx.op(Opcode::CreateDirectory, 0, b"/data/d"),
        Nak::FileExists,
    );
    assert_nak(
        &fx.op(Opcode::CreateDirectory, 0, b"/data/x/y"),
        Nak::FileNotFound,
    );
    fs::write(fx.data().join("d/f"), b"1").unwrap();
    assert_nak(
        &fx.op(Opcode::RemoveDirectory, 0, b"/data/d"),
        Nak::FailErrno(39),
    );
    assert_nak(
        &fx.op(Opcode::RemoveDirectory, 0, b"/data/d/f"),
        Nak::FailErrno(20),
    );
    fs::remove_file(fx.data().join("d/f")).unwrap();
    assert_ack(&fx.op(Opcode::RemoveDirectory, 0, b"/data/d"));
    assert!(!fx.data().join("d").exists());
    assert_nak(
        &fx.op(Opcode::RemoveDirectory, 0, b"/data/d"),
        Nak::FileNotFound,
    );
}

#[test]
fn truncate_sets_the_length_to_the_offset() {
    let mut fx = Fx::new("trunc");
    fs::write(fx.data().join("f"), b"0123456789").unwrap();
    assert_ack(&fx.op(Opcode::TruncateFile, 4, b"/data/f"));
    assert_eq!(fs::read(fx.data().join("f")).unwrap(), b"0123");
    assert_ack(&fx.op(Opcode::TruncateFile, 6, b"/data/f"));
    assert_eq!(fs::read(fx.data().join("f")).unwrap(), b"0123\0\0");
    assert_nak(
        &fx.op(Opcode::TruncateFile, 0, b"/data/none"),
        Nak::FileNotFound,
    );
}

#[test]
fn rename_moves_within_data_and_never_replaces() {
    let mut fx = Fx::new("rename");
    fs::write(fx.data().join("a"), b"A").unwrap();
    fs::write(fx.data().join("b"), b"B").unwrap();
    assert_nak(
        &fx.op(Opcode::Rename, 0, b"/data/a\0/data/b\0"),
        Nak::FileExists,
    );
    assert_eq!(fs::read(fx.data().join("b")).unwrap(), b"B");
    assert_ack(&fx.op(Opcode::Rename, 0, b"/data/a\0/data/c\0"));
    assert_eq!(fs::read(fx.data().join("c")).unwrap(), b"A");
    assert_nak(
        &fx.op(Opcode::Rename, 0, b"/data/a\0/data/d"),
        Nak::FileNotFound,
    );
    assert_nak(
        &fx.op(Opcode::Rename, 0, b"/data/c\0/log/c"),
        Nak::FileProtected,
    );
    assert_nak(&fx.op(Opcode::Rename, 0, b"/data/c"), Nak::FailErrno(22));
    assert!(fx.data().join("c").exists());
}

#[test]
fn crc32_of_123456789_is_0x2dfd2d88() {
    assert_eq!(crc::crc32(b"123456789"), 0x2DFD_2D88);
    assert_eq!(crc::crc32(b""), 0);
    let whole = crc::crc32(&pattern(1000));
    let split = crc::update(crc::crc32(&pattern(1000)[..333]), &pattern(1000)[333..]);
    assert_eq!(whole, split);
}

#[test]
fn calc_file_crc32_matches_small_files_at_once_and_large_ones_over_polls() {
    let mut fx = Fx::new("crc");
    fs::write(fx.data().join("nine"), b"123456789").unwrap();
    let r = fx.op(Opcode::CalcFileCRC32, 0, b"/data/nine\0");
    assert_ack(&r);
    assert_eq!(u32_of(&r), 0x2DFD_2D88);
    let big = pattern(600_000);
    fs::write(fx.data().join("big"), &big).unwrap();
    fx.seq += 1;
    let req = raw(fx.seq, 0, Opcode::CalcFileCRC32.to_u8(), 0, b"/data/big");
    assert!(
        fx.server
            .handle(client(245, 190), &req, T0, &fx.cfg)
            .is_empty()
    );
    // A repeat while computing is not answered twice.
    assert!(
        fx.server
            .handle(client(245, 190), &req, T0, &fx.cfg)
            .is_empty()
    );
    // 600 000 B at 64 KiB a poll: ten reads, the answer on the eleventh poll (EOF).
    let per_poll: Vec<usize> = (0..13).map(|i| fx.server.poll(T0 + 2 * i).len()).collect();
    assert_eq!(per_poll, [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0]);
    let r = fx.one(&req, T0 + 10);
    // The repeat now gets the cached answer.
    assert_eq!(u32_of(&r), crc::crc32(&big));
    assert_nak(
        &fx.op(Opcode::CalcFileCRC32, 0, b"/data/none"),
        Nak::FileNotFound,
    );
    assert_nak(
        &fx.op(Opcode::CalcFileCRC32, 0, b"/data"),
        Nak::FailErrno(21),
    );
}

#[test]
fn sandbox_escapes_are_file_protected_and_reach_nothing() {
    let mut fx = Fx::new("escape");
    let outside = fx.root.join("outside");
    std::os::unix::fs::symlink(outside.join("secret.txt"), fx.data().join("s.txt")).unwrap();
    std::os::unix::fs::symlink(&outside, fx.data().join("sd")).unwrap();
    let host = format!("{}/secret.txt", outside.display());
    let escapes: Vec<&[u8]> = vec![
        b"../outside/secret.txt",
        b"/log/../../outside/secret.txt",
        b"/log/../../etc/passwd",
        b"/data/../../../etc/passwd",
        b"/etc/passwd",
        host.as_bytes(),
        b"/data/s.txt",
        b"/data/sd/secret.txt",
        b"/data/sd",
        b"/data/a\0b",
        b"/data/.ftp-upload-1-1.part",
        b"/data/\xff",
    ];
    for path in escapes {
        for op in [
            Opcode::OpenFileRO,
            Opcode::ListDirectory,
            Opcode::CalcFileCRC32,
        ] {
            assert_nak(&fx.op(op, 0, path), Nak::FileProtected);
        }
        assert_nak(&fx.op(Opcode::RemoveFile, 0, path), Nak::FileProtected);
        assert_nak(&fx.op(Opcode::CreateFile, 0, path), Nak::FileProtected);
    }
    // A symlink's target is untouched, and so is the link.
    assert_nak(
        &fx.op(Opcode::TruncateFile, 0, b"/data/s.txt"),
        Nak::FileProtected,
    );
    assert_nak(
        &fx.op(Opcode::Rename, 0, b"/data/s.txt\0/data/t"),
        Nak::FileProtected,
    );
    assert_eq!(fs::read(outside.join("secret.txt")).unwrap(), b"secret");
    assert!(fs::symlink_metadata(fx.data().join("s.txt")).is_ok());
    assert_eq!(fx.server.open_sessions(), 0);
}

#[test]
fn dot_dot_that_stays_inside_is_followed() {
    let mut fx = Fx::new("dotdot");
    fs::write(fx.data().join("f"), b"ok").unwrap();
    let r = fx.op(Opcode::OpenFileRO, 0, b"/log/../data/./f");
    assert_eq!(u32_of(&r), 2);
}

#[test]
fn unknown_opcodes_and_oversized_requests_are_refused() {
    let mut fx = Fx::new("unknown");
    assert_nak(&fx.one(&raw(1, 0, 17, 0, b"/"), T0), Nak::UnknownCommand);
    assert_nak(&fx.one(&raw(2, 0, 200, 0, b""), T0), Nak::UnknownCommand);
    let mut r = raw(3, 0, Opcode::ListDirectory.to_u8(), 0, b"/");
    r[4] = 240;
    assert_nak(&fx.one(&r, T0), Nak::InvalidDataSize);
}

#[test]
fn a_repeated_request_gets_the_same_reply_without_acting_twice() {
    let mut fx = Fx::new("dup");
    fs::write(fx.data().join("f"), b"1").unwrap();
    let req = raw(7, 0, Opcode::RemoveFile.to_u8(), 0, b"/data/f");
    let first = fx.one(&req, T0);
    assert_ack(&first);
    fs::write(fx.data().join("f"), b"again").unwrap();
    // The reply was lost and the client resends: ACK again, the new file stays.
    assert_eq!(fx.one(&req, T0 + 500), first);
    assert!(fx.data().join("f").exists());
    // A new request (next seq) is a new removal.
    let next = raw(8, 0, Opcode::RemoveFile.to_u8(), 0, b"/data/f");
    assert_ack(&fx.one(&next, T0 + 600));
    assert!(!fx.data().join("f").exists());
    // The same seq with other bytes (MAVSDK restarts at 0 for each operation) is new too.
    fs::write(fx.data().join("g"), b"1").unwrap();
    let other = raw(8, 0, Opcode::RemoveFile.to_u8(), 0, b"/data/g");
    assert_ack(&fx.one(&other, T0 + 700));
    assert!(!fx.data().join("g").exists());
}

#[test]
fn a_repeat_after_the_window_is_acted_on_again() {
    let mut fx = Fx::new("dupwin");
    let req = raw(3, 0, Opcode::CreateDirectory.to_u8(), 0, b"/data/d");
    assert_ack(&fx.one(&req, T0));
    assert_ack(&fx.one(&req, T0 + DUPLICATE_WINDOW_MS));
    assert_nak(
        &fx.one(&req, T0 + 2 * DUPLICATE_WINDOW_MS + 1),
        Nak::FileExists,
    );
}

#[test]
fn a_repeated_create_and_terminate_ack_again_and_commit_once() {
    let mut fx = Fx::new("dupcreate");
    let create = raw(1, 0, Opcode::CreateFile.to_u8(), 0, b"/data/u");
    assert_ack(&fx.one(&create, T0));
    assert_ack(&fx.one(&create, T0 + 100));
    assert_eq!(fx.server.open_sessions(), 1);
    assert_ack(&fx.one(&raw(2, 0, Opcode::WriteFile.to_u8(), 0, b"abc"), T0 + 200));
    let term = raw(3, 0, Opcode::TerminateSession.to_u8(), 0, b"");
    assert_ack(&fx.one(&term, T0 + 300));
    assert_ack(&fx.one(&term, T0 + 400));
    assert_eq!(fs::read(fx.data().join("u")).unwrap(), b"abc");
}

#[test]
fn sessions_are_per_client_and_limited_to_five() {
    let mut fx = Fx::new("sessions");
    fs::write(fx.data().join("f"), b"1").unwrap();
    for s in 0..5u8 {
        let r = fx.one(&raw(1, s, Opcode::OpenFileRO.to_u8(), 0, b"/data/f"), T0);
        assert_ack(&r);
        assert_eq!(r.session, s);
    }
    let r = fx.one(&raw(1, 5, Opcode::OpenFileRO.to_u8(), 0, b"/data/f"), T0);
    assert_nak(&r, Nak::NoSessionsAvailable);
    // Session 0 is busy: another open on it (new bytes) is Fail, as ArduPilot answers.
    let r = fx.one(&raw(9, 0, Opcode::OpenFileRO.to_u8(), 0, b"/data/f\0"), T0);
    assert_nak(&r, Nak::Fail);
    assert_ack(&fx.one(&raw(10, 4, Opcode::TerminateSession.to_u8(), 0, b""), T0));
    let other = client(255, 230);
    let open = raw(1, 0, Opcode::OpenFileRO.to_u8(), 0, b"/data/f");
    assert_ack(&fx.server.handle(other, &open, T0, &fx.cfg)[0].payload);
    assert_eq!(fx.server.open_sessions(), 5);
}

#[test]
fn replies_go_to_the_requester() {
    let mut fx = Fx::new("to");
    let who = client(17, 42);
    let r = fx.server.handle(who, &raw(1, 3, 0, 0, b""), T0, &fx.cfg);
    assert_eq!(r[0].to, who);
}

/// A decoder written from MAVProxy 1.8.75's `param_ftp.py` `ftp_param_decode`.
fn decode_pck(data: &[u8]) -> Vec<(String, u8, [u8; 4])> {
    let magic = u16::from_le_bytes([data[0], data[1]]);
    assert_eq!(magic, 0x671b);
    let total = u16::from_le_bytes([data[4], data[5]]);
    let mut i = 6;
    let mut last = String::new();
    let mut out = Vec::new();
    while i < data.len() {
        if data[i] == 0 {
            i += 1;
            continue;
        }
        let ptype = data[i] & 0x0f;
        assert_eq!(data[i] >> 4, 0, "no flags");
        let plen = data[i + 1];
        let name_len = usize::from(plen >> 4) + 1;
        let common = usize::from(plen & 0x0f);
        let name = format!(
            "{}{}",
            &last[..common],
            std::str::from_utf8(&data[i + 2..i + 2 + name_len]).unwrap()
        );
        let len = match ptype {
            1 => 1,
            2 => 2,
            3 | 4 => 4,
            t => panic!("bad type {t}"),
        };
        assert_eq!(len, 4);
        let v = &data[i + 2 + name_len..i + 2 + name_len + 4];
        out.push((name.clone(), ptype, [v[0], v[1], v[2], v[3]]));
        last = name;
        i += 2 + name_len + len;
    }
    assert_eq!(out.len(), usize::from(total));
    out
}

#[test]
fn param_pck_decodes_back_to_every_table_value() {
    let cfg = stack_config();
    let data = param_pck::build(&cfg);
    let decoded = decode_pck(&data);
    assert_eq!(decoded.len(), usize::from(ParamTable::count()));
    assert!(decoded.len() > 50, "{} params", decoded.len());
    for (i, (name, ptype, v)) in decoded.iter().enumerate() {
        let idx = i as u16;
        assert_eq!(Some(name.as_str()), ParamTable::name(idx));
        match ParamTable::get(&cfg, idx) {
            Some(ParamValue::Real32(x)) => {
                assert_eq!(*ptype, 4);
                assert_eq!(f32::from_le_bytes(*v).to_bits(), x.to_bits(), "{name}");
            }
            Some(ParamValue::Int32(x)) => {
                assert_eq!(*ptype, 3);
                assert_eq!(i32::from_le_bytes(*v), x, "{name}");
            }
            None => panic!("{name}"),
        }
    }
    // Prefix sharing makes it smaller than names written out whole.
    let whole: usize = decoded.iter().map(|(n, _, _)| 2 + n.len() + 4).sum();
    assert!(data.len() - 6 < whole, "{} vs {whole}", data.len());
}

#[test]
fn param_pck_shares_prefixes_up_to_15_and_keeps_a_one_byte_suffix() {
    let data = param_pck::pack([
        ("ABCDEFGHIJKLMNOP", ParamValue::Int32(1)),
        ("ABCDEFGHIJKLMNOQ", ParamValue::Real32(2.5)),
        ("ABD", ParamValue::Int32(-3)),
    ]);
    assert_eq!(&data[..6], &[0x1b, 0x67, 3, 0, 3, 0]);
    // Second entry: 15 shared, suffix "Q" (length 1 → nibble 0).
    let second = 6 + 2 + 16 + 4;
    assert_eq!(&data[second..second + 3], &[4, 0x0f, b'Q']);
    let d = decode_pck(&data);
    assert_eq!(d[2].0, "ABD");
    assert_eq!(i32::from_le_bytes(d[2].2), -3);
    assert_eq!(f32::from_le_bytes(d[1].2), 2.5);
}

#[test]
fn param_pck_is_served_read_only_with_the_mavproxy_query() {
    let mut fx = Fx::new("pck");
    let want = param_pck::build(&fx.cfg);
    let r = fx.op(Opcode::OpenFileRO, 0, b"@PARAM/param.pck?withdefaults=1");
    assert_ack(&r);
    assert_eq!(u32_of(&r) as usize, want.len());
    fx.seq += 1;
    let req = raw(fx.seq, 0, Opcode::BurstReadFile.to_u8(), 0, &[]);
    fx.server.handle(client(245, 190), &req, T0, &fx.cfg);
    let got: Vec<u8> = fx
        .drain(T0, 20)
        .concat()
        .into_iter()
        .flat_map(|p| p.data)
        .collect();
    assert_eq!(got, want);
    assert_nak(&fx.op(Opcode::WriteFile, 0, b"x"), Nak::InvalidSession);
    let r = fx.op(Opcode::ListDirectory, 0, b"/@PARAM");
    assert_eq!(entries(&r), [format!("Fparam.pck\t{}", want.len())]);
    let r = fx.op(Opcode::CalcFileCRC32, 0, b"/@PARAM/param.pck");
    assert_eq!(u32_of(&r), crc::crc32(&want));
}

#[test]
fn every_parameter_name_fits_param_pck() {
    for i in 0..ParamTable::count() {
        let n = ParamTable::name(i).unwrap();
        assert!(!n.is_empty() && n.len() <= 16 && n.is_ascii(), "{n}");
    }
}

#[test]
fn virtual_paths_normalise_and_refuse_escapes() {
    let p = |s: &[u8]| vfs::parse(s).map(|v| v.parts);
    assert_eq!(p(b"/a//b/./c/").unwrap(), ["a", "b", "c"]);
    assert_eq!(p(b"a/b/../c\0\0").unwrap(), ["a", "c"]);
    assert!(p(b"/").unwrap().is_empty());
    assert!(matches!(p(b"/.."), Err(VfsError::Protected)));
    assert!(matches!(p(b"a/../../b"), Err(VfsError::Protected)));
    assert!(matches!(p(b"a\0b"), Err(VfsError::Protected)));
    assert!(matches!(p(b"a/.git"), Err(VfsError::Protected)));
}

#[test]
fn an_upload_with_a_failed_write_is_not_committed_and_its_staging_file_is_removed() {
    let fx = Fx::new("failedwrite");
    let temp = fx.data().join(".ftp-upload-test.part");
    let target = fx.data().join("target.bin");
    let file = File::create(&temp).unwrap();
    let session = Session {
        owner: client(245, 190),
        source: Source::Write {
            file,
            staged: Some(Staged {
                temp: temp.clone(),
                target: target.clone(),
            }),
            failed: true,
        },
        last_ms: T0,
        burst: None,
    };
    assert_eq!(close(session, true), Err(Nak::Fail));
    assert!(!temp.exists() && !target.exists());
}

#[test]
fn a_write_after_a_failed_write_is_refused() {
    let mut fx = Fx::new("afterfail");
    assert_ack(&fx.op(Opcode::CreateFile, 0, b"/data/f"));
    if let Some(Session {
        source: Source::Write { failed, .. },
        ..
    }) = fx.server.sessions.get_mut(&(245, 190, 0))
    {
        *failed = true;
    }
    assert_nak(&fx.op(Opcode::WriteFile, 0, b"x"), Nak::Fail);
    assert_nak(&fx.op(Opcode::TerminateSession, 0, &[]), Nak::Fail);
    assert_eq!(fs::read_dir(fx.data()).unwrap().count(), 0);
}
