//! rally's operator CLI, as a library the other rally programs share:
//!
//! - [`program`]: what every program's `main` does (exit codes, a closed pipe, options
//!   that take a leading minus) and the sibling programs `rally` hands commands to;
//! - [`failure`]: how a command fails, and with which exit code;
//! - [`outln!`] / [`errln!`]: printing that never panics;
//! - [`live`]: talking to the running stack over iceoryx2 — `rally launch`, `status`,
//!   `episodes`, `policy push`, `target`;
//! - [`predict`]: `rally predict`, a recorded track's crossing;
//! - [`args`], [`config`], [`policy_file`], [`track_csv`], [`progress`]: arguments,
//!   config files, policy files, track files and progress bars, read and checked the
//!   same way by every program.

pub mod args;
pub mod config;
pub mod failure;
pub mod live;
mod output;
pub mod policy_file;
pub mod predict;
pub mod program;
pub mod progress;
pub mod track_csv;

pub use output::write_csv;
