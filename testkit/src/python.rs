//! Python packages a test needs from PyPI, each in a venv of its own under target/,
//! made on first use: a fresh machine needs only `python3` with `venv`.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::workspace_root;

/// The venv target/`name`, with `requirement` (`package==version`) installed in it once
/// `check` — a command run with the venv's `bin/` first — fails without it. Panics,
/// naming what is missing, when that cannot be done.
pub fn venv(name: &str, requirement: &str, check: &[&str]) -> PathBuf {
    let venv = workspace_root().join("target").join(name);
    let works = |venv: &Path| {
        Command::new(venv.join("bin").join(check[0]))
            .args(&check[1..])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    // Tests in one run ask for the same venv at once: the first to hold the lock makes
    // it, the others wait and find it working.
    std::fs::create_dir_all(venv.parent().expect("target/")).expect("target/ can be created");
    let lock = std::fs::File::create(venv.with_extension("lock"))
        .expect("a lock file beside the venv can be created");
    lock.lock().expect("the venv's lock is taken");
    if !works(&venv) {
        let made = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .expect("python3 (3.8 or newer, with venv) runs");
        assert!(made.success(), "python3 -m venv {} failed", venv.display());
        let installed = Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet", requirement])
            .status()
            .expect("pip runs");
        assert!(installed.success(), "pip install {requirement} failed");
    }
    assert!(works(&venv), "{requirement}: `{}` fails", check.join(" "));
    drop(lock);
    venv
}
