//! rally-program: what every rally program shares, and nothing of the wire (it links
//! neither iceoryx2 nor Zenoh).
//!
//! - [`clock`]: CLOCK_MONOTONIC, absolute deadlines a period apart, and the real-time
//!   set-up (SCHED_FIFO, mlockall, pinning) — rallyd's timer and a backend's pacing;
//! - [`files`]: the files a user names, read as what they must be — a regular file of
//!   bounded size, opened without blocking (a FIFO or `/dev/zero` is refused at once,
//!   not read forever).

pub mod clock;
pub mod files;

pub use files::{FileError, MAX_FILE_BYTES, read_parsed, read_parsed_or_default, read_text};
