//! Times on the wire are u64 nanoseconds: on the sim clock in lockstep, on the backend's
//! CLOCK_MONOTONIC since it started in real time.

/// Seconds to the nanoseconds messages carry (negative and NaN to 0, beyond u64 to its
/// maximum: a saturating cast).
pub fn to_ns(seconds: f64) -> u64 {
    (seconds * 1e9).round().max(0.0) as u64
}

/// Nanoseconds to seconds.
pub fn to_seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}
