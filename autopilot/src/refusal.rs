//! The operator's texts for refusals: every refused command, mission item, parameter or
//! mode change is answered with its MAVLink result code and a STATUSTEXT built here, so all
//! of them read alike and fit one STATUSTEXT (50 bytes, which every client shows whole).
//!
//! The shape is PX4's: the request, then what is wrong with it and the limit it broke, e.g.
//! `"Takeoff refused: 12.0 m above the 10.0 m limit"` or
//! `"Mission refused: item 3 param2 1, must be 0"`.

use std::fmt::Display;

/// The length of STATUSTEXT's `text` field, bytes.
pub const STATUSTEXT_LEN: usize = 50;

/// `"{what} refused: {why}"`, cut to [`STATUSTEXT_LEN`] bytes on a character boundary.
pub fn text(what: &str, why: impl Display) -> String {
    fit(format!("{what} refused: {why}"))
}

/// `"{what} refused: {value} {unit}, limit {limit} {unit}"` with one decimal.
pub fn over_limit(what: &str, value: f64, limit: f64, unit: &str) -> String {
    text(
        what,
        format_args!("{value:.1} {unit}, limit {limit:.1} {unit}"),
    )
}

/// Cut `s` to at most [`STATUSTEXT_LEN`] bytes, never inside a character.
pub fn fit(mut s: String) -> String {
    if s.len() > STATUSTEXT_LEN {
        let mut end = STATUSTEXT_LEN;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        s.truncate(end);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texts_name_the_request_and_fit_one_statustext() {
        assert_eq!(
            over_limit("Speed", 6.0, 5.0, "m/s"),
            "Speed refused: 6.0 m/s, limit 5.0 m/s"
        );
        let long = text("Mission", "x".repeat(80));
        assert_eq!(long.len(), STATUSTEXT_LEN);
        assert!(long.starts_with("Mission refused: xxx"));
        // A multi-byte character across the cut is dropped whole.
        let s = fit(format!("{}°C", "a".repeat(49)));
        assert_eq!(s, "a".repeat(49));
    }
}
