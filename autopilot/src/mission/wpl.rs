//! QGC WPL 110 mission files, as written by MAVProxy `wp save` and read by `wp load` and
//! pymavlink's `MAVWPLoader` (mavlink.md §3, §4).
//!
//! Format: a first line `QGC WPL 110`, then one item per line with 12 tab-separated fields:
//! seq, current, frame, command, p1, p2, p3, p4, x (lat, deg), y (lon, deg), z (m),
//! autocontinue. ArduPilot files carry the "home" position as line seq 0; it is returned as
//! item 0 unchanged and the caller decides what to do with it.

use std::fmt::Write as _;

use super::item::{Item, mav_cmd_from_id, mav_frame_from_id};

/// The header line.
const HEADER: &str = "QGC WPL 110";

/// Field names in line order, for error messages.
const FIELDS: [&str; 12] = [
    "seq",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "autocontinue",
];

/// Why a WPL file was refused. Line numbers are 1-based, as an editor shows them.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WplError {
    /// The first line is not `QGC WPL 110`.
    #[error("line 1: expected header \"QGC WPL 110\", found {found:?}")]
    Header {
        /// What the first line held.
        found: String,
    },
    /// An item line does not have 12 fields.
    #[error("line {line}: expected 12 fields, found {found}")]
    FieldCount {
        /// 1-based line number.
        line: usize,
        /// Number of fields found.
        found: usize,
    },
    /// A field does not parse (or is out of range for its type).
    #[error("line {line}: field {field} ({text:?}) is not valid")]
    Field {
        /// 1-based line number.
        line: usize,
        /// Field name (`seq`, `frame`, `param1`, …).
        field: &'static str,
        /// The text found.
        text: String,
    },
    /// The seq field does not count up from 0.
    #[error("line {line}: field seq is {found}, expected {expected}")]
    Sequence {
        /// 1-based line number.
        line: usize,
        /// The seq the line should have.
        expected: u16,
        /// The seq it has.
        found: u16,
    },
}

/// Parse a QGC WPL 110 file. Blank lines and lines starting with `#` are skipped; fields
/// may be separated by tabs or spaces (as pymavlink accepts). Item seqs must be 0, 1, 2, ….
pub fn parse_wpl(text: &str) -> Result<Vec<Item>, WplError> {
    let mut lines = text.lines().enumerate();
    let first = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    if first != HEADER {
        return Err(WplError::Header {
            found: first.to_string(),
        });
    }
    let mut items = Vec::new();
    for (index, raw) in lines {
        let line = index + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = trimmed.split_whitespace().collect();
        if fields.len() != FIELDS.len() {
            return Err(WplError::FieldCount {
                line,
                found: fields.len(),
            });
        }
        let bad = |i: usize| WplError::Field {
            line,
            field: FIELDS[i],
            text: fields[i].to_string(),
        };
        let int = |i: usize| fields[i].parse::<u16>().map_err(|_| bad(i));
        let flag = |i: usize| match fields[i] {
            "0" => Ok(false),
            "1" => Ok(true),
            _ => Err(bad(i)),
        };
        let f32_at = |i: usize| fields[i].parse::<f32>().map_err(|_| bad(i));
        let f64_at = |i: usize| fields[i].parse::<f64>().map_err(|_| bad(i));

        let seq = int(0)?;
        let expected = u16::try_from(items.len()).map_err(|_| bad(0))?;
        if seq != expected {
            return Err(WplError::Sequence {
                line,
                expected,
                found: seq,
            });
        }
        let current = flag(1)?;
        let frame = u8::try_from(int(2)?)
            .ok()
            .and_then(mav_frame_from_id)
            .ok_or_else(|| bad(2))?;
        let command = mav_cmd_from_id(int(3)?).ok_or_else(|| bad(3))?;
        let param = [f32_at(4)?, f32_at(5)?, f32_at(6)?, f32_at(7)?];
        let (x, y, z) = (f64_at(8)?, f64_at(9)?, f32_at(10)?);
        let autocontinue = flag(11)?;
        items.push(Item {
            seq,
            frame,
            command,
            current,
            autocontinue,
            param,
            x,
            y,
            z,
        });
    }
    Ok(items)
}

/// Write items as a QGC WPL 110 file (tab-separated, one item per line, trailing newline).
/// Numbers use the shortest text that reads back to the same value, so
/// `parse_wpl(&format_wpl(items))` returns the items bit for bit (seq renumbered 0, 1, …).
pub fn format_wpl(items: &[Item]) -> String {
    let mut out = String::with_capacity(64 * (items.len() + 1));
    out.push_str(HEADER);
    out.push('\n');
    for (seq, it) in items.iter().enumerate() {
        // Writing to a String cannot fail.
        let _ = writeln!(
            out,
            "{seq}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}",
            u8::from(it.current),
            it.frame as u32,
            it.command as u32,
            it.param[0],
            it.param[1],
            it.param[2],
            it.param[3],
            it.x,
            it.y,
            it.z,
            u8::from(it.autocontinue),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavCmd, MavFrame};

    /// A MAVProxy `wp save` style file with the ArduPilot home line at seq 0.
    const SAMPLE: &str = include_str!("testdata/sample.waypoints");

    #[test]
    fn the_sample_file_parses_with_home_as_item_0() {
        let items = parse_wpl(SAMPLE).unwrap();
        assert_eq!(items.len(), 6);
        let home = &items[0];
        assert_eq!(home.frame, MavFrame::MAV_FRAME_GLOBAL);
        assert_eq!(home.command, MavCmd::MAV_CMD_NAV_WAYPOINT);
        assert!(home.current);
        assert_eq!((home.x, home.y, home.z), (47.397742, 8.545594, 488.0));
        assert_eq!(items[1].command, MavCmd::MAV_CMD_NAV_TAKEOFF);
        assert_eq!(items[1].frame, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT);
        assert_eq!(items[1].z, 2.5);
        assert_eq!(items[3].command, MavCmd::MAV_CMD_NAV_LOITER_TURNS);
        assert_eq!(items[3].param[2], -1.5);
        assert_eq!(items[4].command, MavCmd::MAV_CMD_DO_CHANGE_SPEED);
        assert_eq!(items[5].command, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH);
        assert!(items.iter().all(|i| i.autocontinue));
    }

    #[test]
    fn the_sample_file_round_trips_bit_for_bit() {
        let items = parse_wpl(SAMPLE).unwrap();
        let text = format_wpl(&items);
        assert!(text.starts_with("QGC WPL 110\n0\t1\t0\t16\t"));
        let again = parse_wpl(&text).unwrap();
        assert_eq!(again.len(), items.len());
        for (a, b) in items.iter().zip(again.iter()) {
            assert!(a.same_bits(b), "{a:?} != {b:?}");
        }
        assert_eq!(format_wpl(&again), text);
    }

    #[test]
    fn nan_parameters_round_trip() {
        let mut items = parse_wpl(SAMPLE).unwrap();
        items[2].param[3] = f32::NAN;
        let again = parse_wpl(&format_wpl(&items)).unwrap();
        assert!(again[2].param[3].is_nan());
    }

    #[test]
    fn a_bad_number_names_the_line_and_field() {
        let text = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.0\t8.0\t488\t1\n\
                    1\t0\t3\t16\t0\t0\t0\t0\t47.0\teight\t10\t1\n";
        assert_eq!(
            parse_wpl(text),
            Err(WplError::Field {
                line: 3,
                field: "y",
                text: "eight".into()
            })
        );
        let msg = parse_wpl(text).unwrap_err().to_string();
        assert!(msg.contains("line 3") && msg.contains("field y"), "{msg}");
    }

    #[test]
    fn malformed_files_are_refused_with_the_reason() {
        assert!(matches!(
            parse_wpl("QGC WPL 100\n"),
            Err(WplError::Header { .. })
        ));
        assert_eq!(
            parse_wpl("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\n"),
            Err(WplError::FieldCount { line: 2, found: 7 })
        );
        assert_eq!(
            parse_wpl("QGC WPL 110\n0\t1\t0\t42424\t0\t0\t0\t0\t0\t0\t0\t1\n"),
            Err(WplError::Field {
                line: 2,
                field: "command",
                text: "42424".into()
            })
        );
        assert_eq!(
            parse_wpl("QGC WPL 110\n0\t1\t99\t16\t0\t0\t0\t0\t0\t0\t0\t1\n"),
            Err(WplError::Field {
                line: 2,
                field: "frame",
                text: "99".into()
            })
        );
        assert_eq!(
            parse_wpl("QGC WPL 110\n1\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n"),
            Err(WplError::Sequence {
                line: 2,
                expected: 0,
                found: 1
            })
        );
    }
}
