#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};

use mavlink::dialects::common::{
    LOG_DATA_DATA, LOG_ENTRY_DATA, LOG_REQUEST_DATA_DATA, LOG_REQUEST_LIST_DATA, MavMessage,
};

use super::*;

/// Pseudorandom bytes (xorshift64*), the same for the same seed.
pub(crate) fn noise(seed: u64, len: usize) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..len)
        .map(|_| {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 56) as u8
        })
        .collect()
}

/// An in-memory log folder.
#[derive(Default)]
struct MemStore {
    files: BTreeMap<(String, String), (EntryKind, Vec<u8>)>,
    dirs: BTreeSet<String>,
    reads: usize,
}

impl MemStore {
    fn put(&mut self, dir: &str, name: &str, bytes: Vec<u8>) {
        self.dirs.insert(dir.to_owned());
        self.files
            .insert((dir.into(), name.into()), (EntryKind::File, bytes));
    }
    fn put_other(&mut self, dir: &str, name: &str) {
        self.dirs.insert(dir.to_owned());
        self.files
            .insert((dir.into(), name.into()), (EntryKind::Other, Vec::new()));
    }
    fn bytes(&self, dir: &str, name: &str) -> &[u8] {
        &self.files[&(dir.to_owned(), name.to_owned())].1
    }
}

impl LogStore for MemStore {
    fn scan(&mut self) -> Result<Vec<ScanEntry>, StoreError> {
        Ok(self
            .files
            .iter()
            .map(|((dir, name), (kind, bytes))| ScanEntry {
                dir: dir.clone(),
                name: name.clone(),
                kind: *kind,
                size_bytes: bytes.len() as u64,
            })
            .collect())
    }
    fn read_at(
        &mut self,
        dir: &str,
        name: &str,
        offset: u64,
        buf: &mut [u8],
    ) -> Result<usize, StoreError> {
        self.reads += 1;
        let bytes = &self.files[&(dir.to_owned(), name.to_owned())].1;
        let from = (offset as usize).min(bytes.len());
        let n = buf.len().min(bytes.len() - from);
        buf[..n].copy_from_slice(&bytes[from..from + n]);
        Ok(n)
    }
    fn remove(&mut self, dir: &str, name: &str) -> Result<(), StoreError> {
        self.files.remove(&(dir.to_owned(), name.to_owned()));
        Ok(())
    }
    fn remove_dir_if_empty(&mut self, dir: &str) -> Result<bool, StoreError> {
        if self.files.keys().any(|(d, _)| d == dir) {
            return Ok(false);
        }
        Ok(self.dirs.remove(dir))
    }
}

/// Four flights over three days (sizes 0 B to 2.5 MB), listed out of order, plus what must
/// not be listed.
fn folder() -> MemStore {
    let mut s = MemStore::default();
    s.put("2026-12-24", "18_44_05.ulg", noise(1, 100_003));
    s.put("2026-12-23", "09_00_00.ulg", noise(2, 0));
    s.put("2026-12-24", "07_15_30.ulg", noise(3, 4_321));
    s.put("2027-01-02", "00_00_59.ulg", noise(4, 2_500_000));
    // Not logs: other extensions, bad names, a symlink, a folder that is not a date.
    s.put("2026-12-24", "18_44_05.ulg.tmp", noise(5, 10));
    s.put("2026-12-24", "18_44_05.ULG", noise(6, 10));
    s.put("2026-12-24", "24_00_00.ulg", noise(7, 10));
    s.put("2026-12-24", "1844_05.ulg", noise(8, 10));
    s.put("2026-02-29", "10_00_00.ulg", noise(9, 10));
    s.put("sess001", "log001.ulg", noise(10, 10));
    s.put_other("2026-12-24", "19_00_00.ulg");
    s
}

fn list_req(start: u16, end: u16) -> LOG_REQUEST_LIST_DATA {
    LOG_REQUEST_LIST_DATA {
        start,
        end,
        target_system: 1,
        target_component: 1,
    }
}

fn data_req(id: u16, ofs: u32, count: u32) -> LOG_REQUEST_DATA_DATA {
    LOG_REQUEST_DATA_DATA {
        ofs,
        count,
        id,
        target_system: 1,
        target_component: 1,
    }
}

fn entries(msgs: &[MavMessage]) -> Vec<LOG_ENTRY_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::LOG_ENTRY(e) => Some(e.clone()),
            _ => None,
        })
        .collect()
}

fn datas(msgs: &[MavMessage]) -> Vec<LOG_DATA_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::LOG_DATA(d) => Some(d.clone()),
            _ => None,
        })
        .collect()
}

/// Poll until the handler is idle (at most `max_polls`); every message, and the largest
/// number sent by one poll.
fn drain(h: &mut LogHandler, s: &mut MemStore, max_polls: usize) -> (Vec<MavMessage>, usize) {
    let mut all = Vec::new();
    let mut most = 0;
    for _ in 0..max_polls {
        let out = h.poll(s).unwrap();
        most = most.max(out.len());
        all.extend(out);
        if !h.is_busy() {
            break;
        }
    }
    (all, most)
}

#[test]
fn names_give_utc_times_and_invalid_names_none() {
    assert_eq!(
        log_time_utc("2026-12-24", "18_44_05.ulg"),
        Some(1_798_137_845)
    );
    assert_eq!(
        log_time_utc("2024-02-29", "23_59_59.ulg"),
        Some(1_709_251_199)
    );
    assert_eq!(
        log_time_utc("2000-03-01", "00_00_00.ulg"),
        Some(951_868_800)
    );
    assert_eq!(log_time_utc("1970-01-01", "00_00_00.ulg"), Some(0));
    // Before 1970: a log, with no time.
    assert_eq!(log_time_utc("1969-12-31", "23_59_59.ulg"), Some(0));
    for (dir, name) in [
        ("2023-02-29", "10_00_00.ulg"),
        ("2026-13-01", "10_00_00.ulg"),
        ("2026-04-31", "10_00_00.ulg"),
        ("2026-12-24", "24_00_00.ulg"),
        ("2026-12-24", "12_60_00.ulg"),
        ("2026-12-24", "12_00_60.ulg"),
        ("2026-12-24", "12_00_00.ULG"),
        ("2026-12-24", "12_00_00.ulg.tmp"),
        ("2026-12-24", "12-00-00.ulg"),
        ("2026_12_24", "12_00_00.ulg"),
        ("2026-12-2x", "12_00_00.ulg"),
        ("sess001", "log001.ulg"),
    ] {
        assert_eq!(log_time_utc(dir, name), None, "{dir}/{name}");
    }
}

#[test]
fn the_listing_is_oldest_first_with_sizes_and_times_and_nothing_else() {
    let mut s = folder();
    let logs = listing(s.scan().unwrap());
    let got: Vec<(&str, &str, u32, u32)> = logs
        .iter()
        .map(|l| (l.dir.as_str(), l.name.as_str(), l.size_bytes, l.time_utc_s))
        .collect();
    assert_eq!(
        got,
        vec![
            ("2026-12-23", "09_00_00.ulg", 0, 1_798_016_400),
            ("2026-12-24", "07_15_30.ulg", 4_321, 1_798_096_530),
            ("2026-12-24", "18_44_05.ulg", 100_003, 1_798_137_845),
            ("2027-01-02", "00_00_59.ulg", 2_500_000, 1_798_848_059),
        ]
    );
}

#[test]
fn log_request_list_answers_one_entry_per_log_with_ids_count_and_last() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    let (out, _) = drain(&mut h, &mut s, 10);
    let e = entries(&out);
    let got: Vec<(u16, u16, u16, u32, u32)> = e
        .iter()
        .map(|e| (e.id, e.num_logs, e.last_log_num, e.size, e.time_utc))
        .collect();
    assert_eq!(
        got,
        vec![
            (0, 4, 3, 0, 1_798_016_400),
            (1, 4, 3, 4_321, 1_798_096_530),
            (2, 4, 3, 100_003, 1_798_137_845),
            (3, 4, 3, 2_500_000, 1_798_848_059),
        ]
    );
    // A part of the list: ids 1 and 2 only.
    h.request_list(&list_req(1, 2), &mut s).unwrap();
    let ids: Vec<u16> = entries(&drain(&mut h, &mut s, 10).0)
        .iter()
        .map(|e| e.id)
        .collect();
    assert_eq!(ids, vec![1, 2]);
    // An end beyond the list is clamped; a start beyond it gets nothing (PX4).
    h.request_list(&list_req(3, 100), &mut s).unwrap();
    let e = entries(&drain(&mut h, &mut s, 10).0);
    assert_eq!(
        e.iter().map(|e| (e.id, e.last_log_num)).collect::<Vec<_>>(),
        vec![(3, 3)]
    );
    h.request_list(&list_req(4, 0xFFFF), &mut s).unwrap();
    assert!(drain(&mut h, &mut s, 10).0.is_empty());
}

#[test]
fn a_new_flight_gets_the_next_id_and_the_older_ids_stay() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    let before: Vec<(u16, u32)> = entries(&drain(&mut h, &mut s, 10).0)
        .iter()
        .map(|e| (e.id, e.time_utc))
        .collect();
    s.put("2027-01-02", "08_30_00.ulg", noise(11, 777));
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    let after = entries(&drain(&mut h, &mut s, 10).0);
    assert_eq!(after.len(), 5);
    let old: Vec<(u16, u32)> = after[..4].iter().map(|e| (e.id, e.time_utc)).collect();
    assert_eq!(old, before);
    assert_eq!((after[4].id, after[4].num_logs, after[4].size), (4, 5, 777));
}

#[test]
fn no_logs_is_one_entry_with_num_logs_zero() {
    let mut s = MemStore::default();
    s.put("2026-12-24", "notes.txt", noise(1, 5));
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    let e = entries(&drain(&mut h, &mut s, 10).0);
    assert_eq!(e.len(), 1);
    assert_eq!(
        (e[0].id, e[0].num_logs, e[0].last_log_num, e[0].size),
        (0, 0, 0, 0)
    );
    // No folder at all: the same.
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut NoLogs).unwrap();
    let out = h.poll(&mut NoLogs).unwrap();
    assert_eq!(entries(&out)[0].num_logs, 0);
}

#[test]
fn entries_are_paced_at_most_per_tick_messages_a_poll() {
    let mut s = MemStore::default();
    for i in 0..40u32 {
        s.put(
            "2026-12-24",
            &format!("10_{:02}_{:02}.ulg", i / 60, i % 60),
            noise(u64::from(i), 3),
        );
    }
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    let sizes: Vec<usize> = (0..4).map(|_| h.poll(&mut s).unwrap().len()).collect();
    assert_eq!(sizes, vec![16, 16, 8, 0]);
}

/// Download log `id` as MAVSDK does: chunks of 512 × 90 bytes; within a chunk, after the
/// stream stops, re-request the first missing range until the chunk is whole. `lose(n)`
/// says whether the n-th LOG_DATA sent is lost. Returns the file, the requests sent and
/// the largest number of messages one poll sent.
fn download(
    h: &mut LogHandler,
    s: &mut MemStore,
    id: u16,
    size: usize,
    mut lose: impl FnMut(usize) -> bool,
) -> (Vec<u8>, usize, usize) {
    const CHUNK: usize = 512 * LOG_DATA_LEN;
    let mut file = vec![0u8; size];
    let mut requests = 0;
    let mut most = 0;
    let mut sent = 0;
    for chunk_start in (0..size).step_by(CHUNK) {
        let chunk_len = CHUNK.min(size - chunk_start);
        let bins = chunk_len.div_ceil(LOG_DATA_LEN);
        let mut have = vec![false; bins];
        let (mut ofs, mut count) = (chunk_start, chunk_len);
        for _ in 0..200 {
            h.request_data(&data_req(id, ofs as u32, count as u32));
            requests += 1;
            let (out, m) = drain(h, s, 10_000);
            most = most.max(m);
            for d in datas(&out) {
                sent += 1;
                if lose(sent) {
                    continue;
                }
                assert_eq!(d.id, id);
                assert!(d.count as usize <= LOG_DATA_LEN);
                let at = d.ofs as usize;
                file[at..at + d.count as usize].copy_from_slice(&d.data[..d.count as usize]);
                have[(at - chunk_start) / LOG_DATA_LEN] = true;
            }
            let Some(first) = have.iter().position(|b| !b) else {
                break;
            };
            let run = have[first..].iter().take_while(|b| !**b).count();
            ofs = chunk_start + first * LOG_DATA_LEN;
            count = run * LOG_DATA_LEN;
        }
        assert!(have.iter().all(|b| *b), "chunk at {chunk_start} incomplete");
    }
    (file, requests, most)
}

#[test]
fn a_whole_file_reassembles_byte_identical_in_90_byte_log_data() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    drain(&mut h, &mut s, 10);
    let (file, requests, most) = download(&mut h, &mut s, 2, 100_003, |_| false);
    assert_eq!(file, s.bytes("2026-12-24", "18_44_05.ulg"));
    // 100003 bytes = 2 full chunks of 46080 + 7843: three requests, no re-request.
    assert_eq!(requests, 3);
    assert_eq!(most, 16);
    // The last LOG_DATA of the file is short: 100003 - 1111 * 90 = 13 bytes.
    h.request_data(&data_req(2, 99_990, 90));
    let d = datas(&h.poll(&mut s).unwrap());
    assert_eq!((d.len(), d[0].ofs, d[0].count), (1, 99_990, 13));
    assert_eq!(&d[0].data[13..], &[0u8; 77][..]);
}

#[test]
fn lost_log_data_are_recovered_by_re_requests_at_20_percent_loss() {
    let mut s = folder();
    let mut h = LogHandler::default();
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    drain(&mut h, &mut s, 10);
    let size = 2_500_000;
    let drop = noise(42, 200_000);
    let mut lost = 0;
    let (file, requests, _) = download(&mut h, &mut s, 3, size, |n| {
        // About one LOG_DATA in five lost (bytes below 51 of 256).
        let l = drop[n % drop.len()] < 51;
        lost += usize::from(l);
        l
    });
    assert_eq!(file, s.bytes("2027-01-02", "00_00_59.ulg"));
    let first_pass = size.div_ceil(LOG_DATA_LEN);
    assert!(lost > first_pass / 6, "{lost} of {first_pass} lost");
    // 55 chunks, and re-requests for the holes.
    assert!(requests > 55 * 3, "{requests} requests");
}

#[test]
fn a_new_request_replaces_the_one_in_progress_and_end_stops_it() {
    let mut s = folder();
    let mut h = LogHandler::new(4, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    drain(&mut h, &mut s, 10);
    h.request_data(&data_req(3, 0, 46_080));
    let first: Vec<u32> = datas(&h.poll(&mut s).unwrap())
        .iter()
        .map(|d| d.ofs)
        .collect();
    assert_eq!(first, vec![0, 90, 180, 270]);
    h.request_data(&data_req(2, 9_000, 180));
    let (out, _) = drain(&mut h, &mut s, 10);
    let d = datas(&out);
    assert_eq!(
        d.iter().map(|d| (d.id, d.ofs, d.count)).collect::<Vec<_>>(),
        vec![(2, 9_000, 90), (2, 9_090, 90)]
    );
    assert_eq!(
        &d[0].data[..],
        &s.bytes("2026-12-24", "18_44_05.ulg")[9_000..9_090]
    );
    // LOG_REQUEST_END mid-transfer: nothing more.
    h.request_data(&data_req(3, 0, 46_080));
    assert_eq!(h.poll(&mut s).unwrap().len(), 4);
    h.request_end();
    assert!(!h.is_busy());
    assert!(h.poll(&mut s).unwrap().is_empty());
    // The listing survives the end: a new request is served.
    h.request_data(&data_req(1, 0, 90));
    assert_eq!(datas(&h.poll(&mut s).unwrap())[0].count, 90);
}

#[test]
fn bad_ids_offsets_and_requests_before_a_listing_are_answered_as_px4_does() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    // Before any listing: ignored.
    h.request_data(&data_req(0, 0, 90));
    assert!(h.poll(&mut s).unwrap().is_empty());
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    drain(&mut h, &mut s, 10);
    // An id beyond the list: ignored, and it stops the transfer in progress.
    h.request_data(&data_req(3, 0, 46_080));
    h.request_data(&data_req(4, 0, 90));
    assert!(!h.is_busy());
    assert!(h.poll(&mut s).unwrap().is_empty());
    // An offset at or beyond the end, or count 0: one LOG_DATA with count 0.
    for (id, ofs, count) in [
        (1, 4_321, 90),
        (1, 1_000_000, 90),
        (1, 0, 0),
        (0, 0, 46_080),
    ] {
        h.request_data(&data_req(id, ofs, count));
        let d = datas(&h.poll(&mut s).unwrap());
        assert_eq!(
            d.iter().map(|d| (d.id, d.ofs, d.count)).collect::<Vec<_>>(),
            vec![(id, ofs, 0)],
            "{id} {ofs} {count}"
        );
        assert!(!h.is_busy());
    }
    // A count that ends mid-message: the last LOG_DATA stops at the count.
    h.request_data(&data_req(1, 100, 100));
    let d = datas(&drain(&mut h, &mut s, 10).0);
    assert_eq!(
        d.iter().map(|d| (d.ofs, d.count)).collect::<Vec<_>>(),
        vec![(100, 90), (190, 10)]
    );
}

#[test]
fn a_growing_file_is_served_up_to_its_listed_size() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    drain(&mut h, &mut s, 10);
    // The flight goes on: 1000 bytes more after the listing.
    s.put("2026-12-24", "07_15_30.ulg", noise(3, 5_321));
    h.request_data(&data_req(1, 0, 0xFFFF_FFFF));
    let d = datas(&drain(&mut h, &mut s, 100).0);
    let total: usize = d.iter().map(|d| usize::from(d.count)).sum();
    assert_eq!(total, 4_321);
    assert_eq!(d.last().map(|d| (d.ofs, d.count)), Some((4_320, 1)));
    // A new listing sees the new size.
    h.request_list(&list_req(1, 1), &mut s).unwrap();
    assert_eq!(entries(&h.poll(&mut s).unwrap())[0].size, 5_321);
}

#[test]
fn a_file_shorter_than_listed_ends_the_transfer_at_its_end() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    drain(&mut h, &mut s, 10);
    s.put("2026-12-24", "07_15_30.ulg", noise(3, 1_000));
    h.request_data(&data_req(1, 0, 4_321));
    let (out, _) = drain(&mut h, &mut s, 100);
    let total: usize = datas(&out).iter().map(|d| usize::from(d.count)).sum();
    assert_eq!(total, 1_000);
    assert!(!h.is_busy());
}

#[test]
fn erase_deletes_every_log_and_empty_date_folders_but_nothing_else() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    drain(&mut h, &mut s, 10);
    h.request_data(&data_req(3, 0, 46_080));
    let erased = h.erase(&mut s, None).unwrap();
    assert_eq!(
        erased,
        Erased {
            files: 4,
            folders: 2,
            kept: None
        }
    );
    // 2026-12-23 and 2027-01-02 are gone; 2026-12-24 keeps its non-logs.
    assert_eq!(
        s.dirs.iter().map(String::as_str).collect::<Vec<_>>(),
        vec!["2026-02-29", "2026-12-24", "sess001"]
    );
    assert_eq!(s.files.len(), 7);
    // The transfer stopped and the listing is gone: data requests are ignored.
    assert!(!h.is_busy());
    assert!(h.listing().is_none());
    h.request_data(&data_req(0, 0, 90));
    assert!(h.poll(&mut s).unwrap().is_empty());
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    assert_eq!(entries(&h.poll(&mut s).unwrap())[0].num_logs, 0);
}

#[test]
fn erase_while_armed_spares_the_flight_in_progress() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    let erased = h.erase(&mut s, Some("2027-01-02/00_00_59.ulg")).unwrap();
    assert_eq!(erased.files, 3);
    assert_eq!(erased.kept.as_deref(), Some("2027-01-02/00_00_59.ulg"));
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    let e = entries(&h.poll(&mut s).unwrap());
    assert_eq!(
        e.iter()
            .map(|e| (e.id, e.num_logs, e.size))
            .collect::<Vec<_>>(),
        vec![(0, 1, 2_500_000)]
    );
}

#[test]
fn the_end_of_a_data_answer_is_sent_once_more_unless_it_is_the_end_of_the_log() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 8);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    let polls: Vec<usize> = (0..2).map(|_| h.poll(&mut s).unwrap().len()).collect();
    // Entries are sent once.
    assert_eq!(polls, vec![4, 0]);
    // 1000 bytes from 100 of a 100003-byte log: 12 LOG_DATA (11 × 90 + 10), then the last
    // 8 again.
    h.request_data(&data_req(2, 100, 1_000));
    let polls: Vec<Vec<(u32, u8)>> = (0..3)
        .map(|_| {
            datas(&h.poll(&mut s).unwrap())
                .iter()
                .map(|d| (d.ofs, d.count))
                .collect()
        })
        .collect();
    assert_eq!(polls[0].len(), 12);
    assert_eq!(polls[1], polls[0][4..].to_vec());
    assert_eq!(polls[1].last(), Some(&(1_090, 10)));
    assert!(polls[2].is_empty());
    // Up to the end of the log (4321 bytes = 49 LOG_DATA): not repeated.
    h.request_data(&data_req(1, 0, 0xFFFF_FFFF));
    let (out, _) = drain(&mut h, &mut s, 10);
    assert_eq!(datas(&out).len(), 49);
    // A request replaced before its end is not repeated.
    h.request_data(&data_req(3, 0, 46_080));
    h.poll(&mut s).unwrap();
    h.request_data(&data_req(2, 0, 90));
    assert_eq!(datas(&h.poll(&mut s).unwrap()).len(), 1);
    assert_eq!(datas(&h.poll(&mut s).unwrap()).len(), 1);
    assert!(h.poll(&mut s).unwrap().is_empty());
}

#[test]
fn data_are_read_once_per_poll() {
    let mut s = folder();
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut s).unwrap();
    drain(&mut h, &mut s, 10);
    h.request_data(&data_req(3, 0, 46_080));
    let (out, most) = drain(&mut h, &mut s, 100);
    assert_eq!((datas(&out).len(), most, s.reads), (512, 16, 32));
}

/// A fresh folder under the system's temp dir.
fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("logdl-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[cfg(unix)]
#[test]
fn the_fs_store_lists_only_regular_ulog_files_in_real_date_folders() {
    use std::os::unix::fs::symlink;
    let root = temp_dir("fs-list");
    let day = root.join("2026-12-24");
    std::fs::create_dir_all(&day).unwrap();
    std::fs::create_dir_all(root.join("2026-12-25")).unwrap();
    let a = noise(1, 12_345);
    std::fs::write(day.join("18_44_05.ulg"), &a).unwrap();
    std::fs::write(root.join("2026-12-25/01_02_03.ulg"), noise(2, 0)).unwrap();
    std::fs::write(day.join("18_44_06.txt"), b"x").unwrap();
    std::fs::write(root.join("10_00_00.ulg"), b"x").unwrap();
    std::fs::create_dir_all(day.join("19_00_00.ulg")).unwrap();
    symlink(day.join("18_44_05.ulg"), day.join("20_00_00.ulg")).unwrap();
    symlink(&day, root.join("2026-12-26")).unwrap();
    let mut store = FsLogStore::new(&root);
    let logs = listing(store.scan().unwrap());
    let names: Vec<String> = logs
        .iter()
        .map(|l| format!("{}/{} {}", l.dir, l.name, l.size_bytes))
        .collect();
    assert_eq!(
        names,
        vec!["2026-12-24/18_44_05.ulg 12345", "2026-12-25/01_02_03.ulg 0"]
    );
    let mut buf = vec![0u8; 1_000];
    assert_eq!(
        store
            .read_at("2026-12-24", "18_44_05.ulg", 12_000, &mut buf)
            .unwrap(),
        345
    );
    assert_eq!(&buf[..345], &a[12_000..]);
    assert_eq!(
        store
            .read_at("2026-12-24", "18_44_05.ulg", 100, &mut buf)
            .unwrap(),
        1_000
    );
    assert_eq!(&buf[..], &a[100..1_100]);
    // Erase: the two logs and the folder left empty; the rest stays, the symlink target too.
    let erased = LogHandler::new(16, 0).erase(&mut store, None).unwrap();
    assert_eq!((erased.files, erased.folders), (2, 1));
    assert!(!day.join("18_44_05.ulg").exists());
    assert!(!root.join("2026-12-25").exists());
    assert!(day.join("18_44_06.txt").exists());
    assert!(root.join("10_00_00.ulg").exists());
    assert!(day.join("19_00_00.ulg").is_dir());
    assert!(std::fs::symlink_metadata(day.join("20_00_00.ulg")).is_ok());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_missing_log_folder_has_no_logs() {
    let root = temp_dir("fs-missing").join("not-yet");
    let mut store = FsLogStore::new(&root);
    assert!(store.scan().unwrap().is_empty());
    let mut h = LogHandler::new(16, 0);
    h.request_list(&list_req(0, 0xFFFF), &mut store).unwrap();
    let e = entries(&h.poll(&mut store).unwrap());
    assert_eq!((e.len(), e[0].num_logs), (1, 0));
}

mod through_the_service {
    use std::net::SocketAddr;

    use mavlink::MavHeader;
    use mavlink::dialects::common::{
        LOG_ERASE_DATA, LOG_REQUEST_DATA_DATA, LOG_REQUEST_LIST_DATA, MavMessage,
    };

    use super::{LOG_DATA_LEN, noise, temp_dir};
    use crate::flight::commander::Command;
    use crate::flight::navigator::NavCommand;
    use crate::flight::stack::{FlightStack, StackConfig};
    use crate::link::gcs::codec::{Inbound, decode_datagram};
    use crate::link::gcs::service::{Dest, LinkSpec, Outgoing, Service, ServiceConfig};
    use crate::link::gcs::telemetry::LinkProfile;

    fn stack() -> FlightStack {
        let path = std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/autopilot/mambo.toml"
        ));
        FlightStack::new(StackConfig::load(path).unwrap())
    }

    fn service(stack: &FlightStack, log_dir: &std::path::Path) -> Service {
        let a: SocketAddr = "127.0.0.1:1".parse().unwrap();
        let link = |name| LinkSpec {
            name,
            bind: a,
            remote: a,
            profile: LinkProfile::Normal,
        };
        Service::new(
            ServiceConfig {
                system_id: 1,
                links: vec![link("gcs"), link("api")],
                params_file: None,
                log_dir: Some(log_dir.to_path_buf()),
                data_dir: None,
            },
            stack,
        )
    }

    fn frame(msg: &MavMessage) -> Vec<u8> {
        let mut buf = Vec::new();
        let header = MavHeader {
            system_id: 245,
            component_id: 190,
            sequence: 0,
        };
        mavlink::write_v2_msg(&mut buf, header, msg).unwrap();
        buf
    }

    /// The LOG_* messages of `out`, with the link and destination of their datagram and
    /// the number of frames in it.
    fn log_replies(out: &[Outgoing]) -> Vec<(usize, Dest, usize, MavMessage)> {
        let mut v = Vec::new();
        for o in out {
            let frames = decode_datagram(&o.bytes);
            let n = frames.len();
            for f in frames {
                if let Inbound::Message(_, m) = f
                    && matches!(m, MavMessage::LOG_ENTRY(_) | MavMessage::LOG_DATA(_))
                {
                    v.push((o.link, o.dest, n, m));
                }
            }
        }
        v
    }

    #[test]
    fn the_service_lists_and_serves_a_log_to_the_requester_paced_per_tick() {
        let root = temp_dir("service");
        std::fs::create_dir_all(root.join("2026-12-24")).unwrap();
        let bytes = noise(7, 20_000);
        std::fs::write(root.join("2026-12-24/18_44_05.ulg"), &bytes).unwrap();
        std::fs::write(root.join("2026-12-24/07_00_00.ulg"), noise(8, 10)).unwrap();
        let mut st = stack();
        let mut s = service(&st, &root);
        let peer: SocketAddr = "127.0.0.1:2345".parse().unwrap();
        let list = |target_system| {
            MavMessage::LOG_REQUEST_LIST(LOG_REQUEST_LIST_DATA {
                start: 0,
                end: 0xFFFF,
                target_system,
                target_component: 0,
            })
        };
        // For another system: ignored.
        s.on_datagram(1, peer, &frame(&list(7)), 0.0, &mut st);
        let mut t = 0.0;
        for _ in 0..3 {
            t += 2.0;
            assert!(log_replies(&s.on_tick(t, &mut st)).is_empty());
        }
        // For system 0 on the API link: two entries to the requester on that link.
        s.on_datagram(1, peer, &frame(&list(0)), t, &mut st);
        t += 2.0;
        let r = log_replies(&s.on_tick(t, &mut st));
        let got: Vec<(usize, Dest, u16, u16, u32)> = r
            .iter()
            .filter_map(|(link, dest, _, m)| match m {
                MavMessage::LOG_ENTRY(e) => Some((*link, *dest, e.id, e.num_logs, e.size)),
                _ => None,
            })
            .collect();
        assert_eq!(
            got,
            vec![
                (1, Dest::To(peer), 0, 2, 10),
                (1, Dest::To(peer), 1, 2, 20_000)
            ]
        );
        // The whole of log 1: LOG_DATA on the ticks, at most 32 a tick and 8 a datagram.
        let req = MavMessage::LOG_REQUEST_DATA(LOG_REQUEST_DATA_DATA {
            ofs: 0,
            count: 46_080,
            id: 1,
            target_system: 1,
            target_component: 1,
        });
        assert!(log_replies(&s.on_datagram(1, peer, &frame(&req), t, &mut st)).is_empty());
        let mut file = vec![0u8; bytes.len()];
        let mut per_tick = Vec::new();
        for _ in 0..100 {
            t += 2.0;
            let r = log_replies(&s.on_tick(t, &mut st));
            if r.is_empty() {
                break;
            }
            per_tick.push(r.len());
            for (link, dest, frames, m) in r {
                assert_eq!((link, dest), (1, Dest::To(peer)));
                assert!(frames <= 8, "{frames} frames in a datagram");
                if let MavMessage::LOG_DATA(d) = m {
                    let at = d.ofs as usize;
                    let n = usize::from(d.count);
                    file[at..at + n].copy_from_slice(&d.data[..n]);
                }
            }
        }
        assert_eq!(file, bytes);
        // 20000 bytes = 223 LOG_DATA (222 × 90 + 20): 6 ticks of 32 and one of 31 (the
        // end of the log: not repeated).
        assert_eq!(per_tick.len(), 7);
        assert!(per_tick[..6].iter().all(|n| *n == 32), "{per_tick:?}");
        assert_eq!(per_tick[6], 31);
        assert_eq!(20_000_usize.div_ceil(LOG_DATA_LEN), 223);
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn log_erase_while_armed_keeps_the_flight_in_progress_and_disarmed_erases_all() {
        let root = temp_dir("service-erase");
        for (day, name) in [
            ("2026-12-23", "09_00_00.ulg"),
            ("2026-12-24", "07_15_30.ulg"),
            ("2026-12-24", "18_44_05.ulg"),
        ] {
            std::fs::create_dir_all(root.join(day)).unwrap();
            std::fs::write(root.join(day).join(name), noise(1, 1_000)).unwrap();
        }
        let mut st = stack();
        for k in 1..=4000 {
            st.step(&crate::flight::sensors::resting_frame(k, true), k * 5000);
            if k > 200 && st.estimate().is_valid() {
                break;
            }
        }
        st.navigate(NavCommand::Basic(Command::Arm)).unwrap();
        assert!(st.phase().is_armed());
        // What the recorder sets at arming.
        st.set_flight_log(Some("2026-12-24/18_44_05.ulg".into()));
        let mut s = service(&st, &root);
        let peer: SocketAddr = "127.0.0.1:2345".parse().unwrap();
        let erase = MavMessage::LOG_ERASE(LOG_ERASE_DATA {
            target_system: 1,
            target_component: 1,
        });
        s.on_datagram(0, peer, &frame(&erase), 0.0, &mut st);
        assert!(!root.join("2026-12-23").exists());
        assert!(!root.join("2026-12-24/07_15_30.ulg").exists());
        assert!(root.join("2026-12-24/18_44_05.ulg").exists());
        st.navigate(NavCommand::Basic(Command::Disarm { force: false }))
            .unwrap();
        assert!(!st.phase().is_armed());
        st.set_flight_log(None);
        s.on_datagram(0, peer, &frame(&erase), 10.0, &mut st);
        assert!(!root.join("2026-12-24").exists());
        assert!(root.exists());
        std::fs::remove_dir_all(&root).unwrap();
    }
}
