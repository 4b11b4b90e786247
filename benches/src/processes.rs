//! The processes a benchmark starts: rally's own binaries beside the benchmark's, under an
//! iceoryx2 prefix of their own, stopped (SIGTERM, then reaped) when dropped.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use rally_core::ipc::{PREFIX_VARIABLE, remove_domain};

/// One iceoryx2 domain: every process a benchmark starts shares its prefix, and its
/// shared memory is removed when the domain is dropped (after its processes).
pub struct Domain {
    pub prefix: String,
}

impl Domain {
    pub fn new(name: &str) -> Self {
        Self {
            prefix: format!("rally_{name}_{}_", std::process::id()),
        }
    }

    /// Starts rally binary `name` (built beside this one) from the workspace root, so it
    /// finds config/.
    pub fn spawn(&self, name: &str, args: &[&str]) -> Process {
        let binary = sibling(name);
        let child = Command::new(&binary)
            .current_dir(workspace_root())
            .args(args)
            .env(PREFIX_VARIABLE, &self.prefix)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", binary.display()));
        Process(child)
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = remove_domain(&self.prefix);
    }
}

/// A child process, stopped with SIGTERM and reaped when dropped.
pub struct Process(pub Child);

impl Drop for Process {
    fn drop(&mut self) {
        // Safety: a plain kill(2) of our own child.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

/// A binary built next to the running one (`cargo build --release --workspace` builds
/// them all into target/release).
pub fn sibling(name: &str) -> PathBuf {
    let here = std::env::current_exe().expect("the benchmark's own path");
    let binary = here.with_file_name(name);
    assert!(
        binary.exists(),
        "{} is missing: cargo build --release --workspace",
        binary.display()
    );
    binary
}

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}
