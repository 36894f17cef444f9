//! The CRC32 of CalcFileCRC32: the reflected CRC-32 polynomial (0xEDB88320) run from a
//! zero seed with no final inversion. That is what PX4 (`crc32part(buf, len, 0)` in
//! `mavlink_ftp.cpp` `_workCalcFileCRC32`) and ArduPilot (`crc_crc32`) return, and what
//! MAVProxy 1.8.75 compares against (`mavproxy_ftp.py` `local_file_crc`: zlib's CRC-32
//! seeded with 0xffffffff and inverted, which cancels zlib's own inversions). It is not the
//! zlib/IEEE CRC-32 (0xCBF43926 for "123456789"; this one gives 0x2DFD2D88). Pure.

/// The byte table of the reflected polynomial, built at compile time.
const TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut r = i as u32;
        let mut bit = 0;
        while bit < 8 {
            r = if r & 1 != 0 {
                (r >> 1) ^ 0xEDB8_8320
            } else {
                r >> 1
            };
            bit += 1;
        }
        t[i] = r;
        i += 1;
    }
    t
};

/// Continue the CRC `crc` over `bytes` (start with 0).
pub fn update(mut crc: u32, bytes: &[u8]) -> u32 {
    for &b in bytes {
        crc = TABLE[((crc ^ u32::from(b)) & 0xff) as usize] ^ (crc >> 8);
    }
    crc
}

/// The CRC of `bytes` alone.
pub fn crc32(bytes: &[u8]) -> u32 {
    update(0, bytes)
}
