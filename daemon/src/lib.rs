//! rallyd, the control daemon, as a library (docs/daemon.md): the binary is a thin shell
//! around [`run::run`].
//!
//! - [`step`]: one tick, whole — inputs checked ([`inputs`]), the backend's word on the
//!   commands ([`backend`]), faults, the [`controller`] (EKF, commit, episode), the
//!   [`safety`] layer — driven alike by the live loop, the replay and the tests;
//! - [`pacer`]: when to tick (own timer, lockstep, clocked by the backend), on
//!   [`rally_program::clock`];
//! - [`faults`]: which faults hold the arm, entered at once and left once their cause
//!   has been gone a while, counted and logged;
//! - [`run`]: the live loop on iceoryx2, with [`telemetry`], the [`outbox`] thread that
//!   publishes it, the reports and the fault log, the [`mailbox`]es to the [`requests`]
//!   thread, the [`record`]er (and the [`motion`] check of a recording's command
//!   stream), and the arm's [`lock`](mod@lock);
//! - [`config`], config/rallyd.toml;
//! - [`allocator`], the global allocator whose pool takes the loop thread's few small
//!   allocations (iceoryx2's, per sample sent), so a tick never calls into the system's.

/// A line on stderr that never panics: rallyd keeps the arm safe whether or not anyone
/// reads its log (a closed stderr makes `eprintln!` panic).
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

pub mod allocator;
pub mod backend;
pub mod config;
pub mod controller;
pub mod faults;
pub mod inputs;
pub mod lock;
pub mod mailbox;
pub mod motion;
pub mod outbox;
pub mod pacer;
pub mod record;
pub mod requests;
pub mod run;
pub mod safety;
pub mod step;
pub mod telemetry;
pub mod worker;
