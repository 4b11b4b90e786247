//! rally-program: what every rally program shares, and nothing of the wire (it links
//! neither iceoryx2 nor Zenoh).
//!
//! - [`entry`]: what every program's `main` does (exit codes, a closed pipe, options
//!   that take a leading minus) and the sibling programs `rally` hands commands to;
//! - [`failure`]: how a command fails, and with which exit code;
//! - [`outln!`] / [`errln!`]: printing that never panics, and [`write_csv`];
//! - [`args`], [`config`], [`policy_file`], [`track_csv`], [`progress`]: arguments,
//!   config files, policy files, track files and progress bars, read and checked the
//!   same way by every program;
//! - [`clock`]: CLOCK_MONOTONIC, absolute deadlines a period apart, and the real-time
//!   set-up (SCHED_FIFO, mlockall, pinning) — rallyd's timer and a backend's pacing;
//! - [`files`]: the files a user names, read as what they must be — a regular file of
//!   bounded size, opened without blocking (a FIFO or `/dev/zero` is refused at once,
//!   not read forever).

pub mod args;
pub mod clock;
pub mod config;
pub mod entry;
pub mod failure;
pub mod files;
mod output;
pub mod policy_file;
pub mod progress;
pub mod track_csv;

pub use failure::Failure;
pub use files::{FileError, MAX_FILE_BYTES, read_parsed, read_parsed_or_default, read_text};
pub use output::write_csv;
