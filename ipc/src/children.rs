//! Programs run as children in a domain of their own — the demo's stack and the
//! whole-stack tests both start and stop them this way: each child gets the domain's
//! prefix, and a stop is SIGTERM (a clean exit releases the child's shared memory, and
//! rallyd retracts the arm) with a grace period before SIGKILL.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::PREFIX_VARIABLE;

/// `program` set to run in the domain of `prefix`, from `folder` (where it reads
/// config/), its stdout discarded; the caller adds the arguments and where stderr goes.
pub fn in_domain(program: &Path, prefix: &str, folder: &Path) -> Command {
    let mut command = Command::new(program);
    command
        .current_dir(folder)
        .env(PREFIX_VARIABLE, prefix)
        .stdout(Stdio::null());
    command
}

/// Sends `signal` to `child` (nothing if it has been reaped: its pid is then not ours to
/// signal, and `try_wait` first makes sure).
pub fn signal(child: &mut Child, signal: i32) {
    if matches!(child.try_wait(), Ok(None)) {
        // SAFETY: kill(2) on our own child, which try_wait just found not yet reaped.
        unsafe { libc::kill(child.id() as libc::pid_t, signal) };
    }
}

/// Stops `children` together: SIGTERM to each, then up to `grace` for all of them to
/// exit, then SIGKILL to any left; every child is reaped.
pub fn stop_all<'c>(children: impl IntoIterator<Item = &'c mut Child>, grace: Duration) {
    let mut children: Vec<&mut Child> = children.into_iter().collect();
    for child in &mut children {
        signal(child, libc::SIGTERM);
    }
    let until = Instant::now() + grace;
    for child in &mut children {
        while matches!(child.try_wait(), Ok(None)) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(10));
        }
        if matches!(child.try_wait(), Ok(None)) {
            let _ = child.kill();
        }
        let _ = child.wait();
    }
}
