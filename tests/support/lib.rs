//! Helpers for the end-to-end tests (filled in with the SITL processes).
