//! rally's operator CLI, as a library the programs that talk to a running stack share:
//!
//! - [`live`]: talking to the running stack over iceoryx2 — `rally launch`, `status`,
//!   `episodes`, `policy push`, `target` — and, through its bridge, to a stack on
//!   another machine;
//! - [`predict`]: `rally predict`, a recorded track's crossing.
//!
//! What every program shares without the wire (exit codes, failures, printing, argument
//! and file readers) is rally-program's; the request-then-wait helpers are rally-ipc's.

pub mod live;
pub mod predict;
