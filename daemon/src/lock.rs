//! One rallyd per arm. A second controller commanding the same arm is the most
//! dangerous fault a daemon can have, so a rallyd takes an exclusive lock on its domain
//! before it opens a port, and a second one refuses to start, naming the first's pid.
//! The lock is flock(2)'s: the kernel releases it when its holder dies, however it
//! dies, so a lock left by a killed rallyd never blocks a restart. (iceoryx2 refuses a
//! second publisher of joint commands too; this says who holds the arm.)

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "another rallyd (pid {pid}) already controls the arm of this domain ({}); stop it first",
        path.display()
    )]
    Held { pid: String, path: PathBuf },
    #[error("the lock file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Held for as long as rallyd runs.
pub struct ArmLock {
    _file: File,
}

/// The lock file of the domain `prefix` (iceoryx2's default domain when None).
pub fn path(prefix: Option<&str>) -> PathBuf {
    std::env::temp_dir()
        .join("rally")
        .join(format!("{}rallyd.lock", prefix.unwrap_or("iox2_")))
}

impl ArmLock {
    pub fn acquire(prefix: Option<&str>) -> Result<Self, LockError> {
        let path = path(prefix);
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        if let Some(folder) = path.parent() {
            std::fs::create_dir_all(folder).map_err(io)?;
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        // SAFETY: flock on a file descriptor we own, open for the whole call.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            return Err(LockError::Held {
                pid: pid.trim().to_owned(),
                path,
            });
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok(Self { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_domain_is_refused_with_the_first_holders_pid() {
        let prefix = format!("rally_lock_test_{}_", std::process::id());
        let first = ArmLock::acquire(Some(&prefix)).unwrap();
        // flock locks belong to the open file: a second open in this process conflicts
        // as a second process would.
        let second = ArmLock::acquire(Some(&prefix));
        match second {
            Err(LockError::Held { pid, .. }) => assert_eq!(pid, std::process::id().to_string()),
            other => panic!("{other:?}", other = other.map(|_| ())),
        }
        drop(first);
        assert!(
            ArmLock::acquire(Some(&prefix)).is_ok(),
            "released when its holder lets go"
        );
        let _ = std::fs::remove_file(path(Some(&prefix)));
    }
}
